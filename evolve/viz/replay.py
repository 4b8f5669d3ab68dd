"""The champion in motion: one greedy episode rendered headless to an animated GIF.

The env is made with `render_mode="rgb_array"`, headless (`evolve.viz.headless`: SDL's dummy
drivers for pygame, and for MuJoCo an OpenGL backend that works without a display). Each frame
gets a header strip with the env, the episode seed, the step and the return so far; the last
frame says how the episode ended and is held a little longer. The episode seed comes from
`evolve.core.seeding.evaluate_episode_seeds(seed, 1)`, the first episode `evolve evaluate --seed SEED`
plays. Nothing is unpickled: the champion is read through `evolve.core.store.load_champion`.
"""

import io
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from matplotlib import font_manager
from PIL import Image, ImageDraw, ImageFont

from evolve import config, envs
from evolve.config.fields import argument
from evolve.core import rundir, seeding
from evolve.core.results import saved_champion, saved_config
from evolve.core.store import write_out
from evolve.envs import EnvInfo, checks
from evolve.errors import ArgumentError, EnvFault, UsageError
from evolve.viz import headless

HEADER = 60  # pixels of the two-line text strip above each frame
HOLD_SECONDS = 1.5  # how long the last frame stays before the GIF loops

FrameSink = Callable[[np.ndarray, int, float, str | None], None]
"""Receives each rendered frame `(H, W, 3)` uint8 with its step, the return so far, and (on the
last frame only) how the episode ended."""


@dataclass
class Replay:
    """One recorded episode.

    Attributes:
        env_id: the env played.
        seed: the episode's reset seed.
        rewards: the reward of each step.
        frames: frames rendered: one before the first step and one after every step.
        terminated: whether the episode ended in a terminal state (else it hit the step limit).
        fps: the env's own rendering rate (its `render_fps` metadata; 30 when it has none).

    """

    env_id: str
    seed: int
    rewards: list[float] = field(default_factory=list)
    frames: int = 0
    terminated: bool = False
    fps: int = 30

    @property
    def episode_return(self) -> float:
        """The undiscounted return."""
        return float(sum(self.rewards))

    @property
    def steps(self) -> int:
        """Transitions played."""
        return len(self.rewards)

    @property
    def ending(self) -> str:
        """How the episode ended, in words."""
        return "terminated" if self.terminated else "step limit reached"


def _frame(env: gym.Env[Any, Any], env_id: str) -> np.ndarray:
    try:
        frame = env.render()
    except gym.error.Error as exc:
        raise UsageError(f"{env_id}: cannot render: {exc}") from exc
    except NotImplementedError as exc:
        raise UsageError(f"{env_id}: does not render rgb_array frames") from exc
    except Exception as exc:
        raise EnvFault(env_id, f"{type(exc).__name__}: {exc}") from exc
    if not isinstance(frame, np.ndarray) or frame.ndim != 3 or frame.shape[2] not in (3, 4):
        raise UsageError(f"{env_id}: does not render rgb_array frames")
    return np.ascontiguousarray(frame[:, :, :3], dtype=np.uint8)


def _check_renders(info: EnvInfo, max_episode_steps: int) -> None:
    """A `UsageError` unless the env lists `rgb_array` among its render modes."""
    plain = envs.make(info, max_episode_steps)
    try:
        modes = list(plain.metadata.get("render_modes") or [])
    finally:
        plain.close()
    if "rgb_array" not in modes:
        listed = ", ".join(map(str, modes)) or "none"
        raise UsageError(f"{info.id} does not render rgb_array frames (its render modes: {listed})")


def record(run_dir: Path, seed: int = 0, on_frame: FrameSink | None = None) -> Replay:
    """Play the run's champion greedily for one episode, rendering every step.

    Args:
        run_dir: the run directory (it must hold a champion).
        seed: picks the episode: its reset seed is `evaluate_episode_seeds(seed, 1)[0]`.
        on_frame: called with each frame as it is rendered (frames are not kept).

    Returns:
        The recorded episode.

    Raises:
        UsageError: no champion yet, an env that cannot render, a policy output that is NaN/inf.
        EnvFault: the env raised an exception.

    """
    seed = argument("seed", seed, int, low=0)
    headless.prepare(config.load_file(run_dir / rundir.CONFIG_FILE).env.id)  # before the env
    cfg, info = saved_config(run_dir)
    best = saved_champion(run_dir, cfg, info)
    episode_seed = seeding.evaluate_episode_seeds(seed, 1)[0]
    _check_renders(info, cfg.env.max_episode_steps)
    try:
        env = gym.make(
            info.id,
            render_mode="rgb_array",
            max_episode_steps=cfg.env.max_episode_steps,
            **info.kwargs,
        )
    except (gym.error.Error, TypeError) as exc:
        raise UsageError(f"{info.id}: cannot render: {exc}") from exc
    replay = Replay(info.id, episode_seed, fps=int(env.metadata.get("render_fps") or 30))
    discrete = isinstance(info.action_space, gym.spaces.Discrete)

    def rendered(ending: str | None) -> None:
        frame = _frame(env, info.id)
        replay.frames += 1
        if on_frame is not None:
            on_frame(frame, replay.steps, replay.episode_return, ending)

    try:
        try:
            obs, _ = env.reset(seed=episode_seed)
        except Exception as exc:
            raise EnvFault(info.id, f"{type(exc).__name__}: {exc}") from exc
        rendered(None)
        done = False
        while not done:
            step = replay.steps
            seen = checks.observations(info.id, env.observation_space, [obs])  # as in training
            actions, finite = best.act(seen, step)
            if not finite[0]:
                raise UsageError(f"the champion's output is NaN/inf at step {step} on {info.id}")
            action = int(actions[0]) if discrete else actions[0]
            try:
                obs, reward, terminated, truncated, _ = env.step(action)
            except Exception as exc:
                raise EnvFault(info.id, f"{type(exc).__name__}: {exc}") from exc
            replay.rewards.append(float(checks.rewards(info.id, [reward])[0]))
            replay.terminated = bool(terminated)
            done = bool(terminated or truncated)
            rendered(replay.ending if done else None)
    finally:
        env.close()
    return replay


def _font(size: int, bold: bool = False) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    """DejaVu Sans, which matplotlib ships; Pillow's own font if it cannot be loaded."""
    props = font_manager.FontProperties(family="DejaVu Sans", weight="bold" if bold else "normal")
    try:
        return ImageFont.truetype(font_manager.findfont(props), size)
    except OSError:
        return ImageFont.load_default()


def _fit(draw: ImageDraw.ImageDraw, text: str, font: Any, width: float) -> str:
    """The text, shortened with an ellipsis until it fits the width."""
    while len(text) > 1 and draw.textlength(text, font=font) > width:
        text = text[:-2] + "…"
    return text


class GifWriter:
    """A frame sink that captions each frame and keeps it as a palette image, then saves a GIF.

    Each frame gets a two-line header: the title, then the return so far and the step (and, on
    the last frame, how the episode ended). Every frame shares the first frame's palette, which
    keeps the file small and the colours steady.
    """

    def __init__(self, title: str) -> None:
        self.title = title
        self.images: list[Image.Image] = []
        self._palette: Image.Image | None = None
        self._font, self._bold = _font(16), _font(18, bold=True)

    def __call__(self, frame: np.ndarray, step: int, total: float, ending: str | None) -> None:
        """Caption and keep one frame."""
        height, width = frame.shape[:2]
        image = Image.new("RGB", (width, height + HEADER), "white")
        image.paste(Image.fromarray(frame), (0, HEADER))
        draw = ImageDraw.Draw(image)
        margin = 10
        title = _fit(draw, self.title, self._font, width - 2 * margin)
        draw.text((margin, 6), title, "#333333", self._font)
        status = f"return {total:.1f}   step {step}" + (f"   ({ending})" if ending else "")
        draw.text(
            (margin, 30), _fit(draw, status, self._bold, width - 2 * margin), "black", self._bold
        )
        draw.line((0, HEADER - 1, width, HEADER - 1), fill="#bbbbbb", width=1)
        if self._palette is None:
            self._palette = image.quantize(colors=255, method=Image.Quantize.MEDIANCUT)
        self.images.append(image.quantize(palette=self._palette, dither=Image.Dither.NONE))

    def save(self, path: Path, fps: float) -> None:
        """Write an animated GIF that loops forever, the last frame held for a moment."""
        if not self.images:
            raise UsageError("no frames to write")
        frame_ms = max(20, 10 * round(100 / fps))  # GIF delays count hundredths of a second
        durations = [frame_ms] * len(self.images)
        durations[-1] = max(frame_ms, int(HOLD_SECONDS * 1000))
        buffer = io.BytesIO()
        self.images[0].save(
            buffer,
            format="GIF",
            save_all=True,
            append_images=self.images[1:],
            duration=durations,
            loop=0,
            disposal=1,
        )
        write_out(path, buffer.getvalue())


def replay_gif(run_dir: Path, out: Path, seed: int = 0, fps: float | None = None) -> Replay:
    """Record the champion's episode and write it to `out` as an animated GIF.

    Args:
        run_dir: the run directory.
        out: the `.gif` to write (its folder is made if needed).
        seed: picks the episode, as `evolve evaluate --seed` does.
        fps: frames per second, 1 to 50 (default: the env's own rate).

    Returns:
        The recorded episode.

    """
    if out.suffix.lower() != ".gif":
        raise ArgumentError("out", out, "replays are written as .gif files")
    if fps is not None:
        fps = argument("fps", fps, float, low=1, high=50)
    cfg_env = config.load_file(run_dir / rundir.CONFIG_FILE).env.id
    writer = GifWriter(f"{cfg_env} · champion of {run_dir.name} · seed {seed}")
    replay = record(run_dir, seed, writer)
    writer.save(out, fps or replay.fps)
    return replay
