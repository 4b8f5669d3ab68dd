"""The champion in motion: one episode rendered headless to an animated GIF."""

import fake_envs  # noqa: F401  (the fake run's env module, named as a user would import it)
import numpy as np
import pytest
from helpers import TINY, file_size_limit, one_line_error, run_cli
from PIL import Image

import evolve
from evolve.errors import UsageError
from evolve.viz import replay


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A CartPole run (episodes cut at 60 steps, to keep the GIF small) and a fake-env run."""
    root = tmp_path_factory.mktemp("replay")
    for name, more in (
        ("cart", {"env.max_episode_steps": 60}),
        ("fake", {"env.id": "fake_envs:Counter-v0"}),
    ):
        config = evolve.make_config(None, {**TINY, "evaluation.backend": "serial", **more})
        evolve.run(config, name=name, directory=root / "populations")
    return root


def frames_of(path):
    with Image.open(path) as gif:
        assert gif.format == "GIF" and gif.info["loop"] == 0
        frames = []
        durations = []
        for k in range(gif.n_frames):
            gif.seek(k)
            frames.append(np.asarray(gif.convert("RGB")))
            durations.append(gif.info["duration"])
    return frames, durations


def test_replay_writes_an_animated_gif_of_the_evaluate_episode(runs):
    result = run_cli("replay", "cart", "--out", "out/cart.gif", cwd=runs)
    assert result.returncode == 0, result.stderr
    for noise in ("pygame", "XDG_RUNTIME_DIR", "ALSA", "Traceback"):  # headless and quiet
        assert noise not in result.stderr + result.stdout, result.stderr
    frames, durations = frames_of(runs / "out" / "cart.gif")
    episode_return = evolve.evaluate(runs / "populations" / "cart", episodes=1, seed=0)["mean"]
    steps = int(episode_return)  # CartPole: reward 1 per step
    assert len(frames) == steps + 1 > 10
    assert f"return {episode_return:.2f} in {steps} steps" in result.stdout
    assert f"{steps + 1} frames" in result.stdout
    assert frames[0].shape == (400 + replay.HEADER, 600, 3)
    assert not np.array_equal(frames[0], frames[len(frames) // 2])  # it moves
    assert durations[0] == 20 and durations[-1] == 1500  # the env's 50 fps; the end is held


def test_record_streams_frames_with_the_running_return(runs):
    seen = []
    episode = replay.record(
        runs / "populations" / "cart",
        seed=3,
        on_frame=lambda frame, step, total, ending: seen.append((frame.shape, step, total, ending)),
    )
    assert episode.frames == len(seen) == episode.steps + 1
    assert [s[1] for s in seen] == list(range(episode.steps + 1))
    assert [s[2] for s in seen] == [float(k) for k in range(episode.steps + 1)]
    assert [s[3] for s in seen[:-1]] == [None] * episode.steps
    assert seen[-1][3] == episode.ending
    assert episode.seed != replay.record(runs / "populations" / "cart", seed=4).seed


def test_bad_replays_are_one_line_and_exit_2(runs):
    in_progress = runs / "populations" / "no-champion"
    in_progress.mkdir(exist_ok=True)
    config_text = (runs / "populations" / "cart" / "config.toml").read_text()
    (in_progress / "config.toml").write_text(config_text)
    cases = [
        (["replay", "nope"], "no run 'nope' in populations"),
        (["replay", "no-champion"], "run no-champion has no champion yet"),
    ]
    for args, expected in cases:
        assert expected in one_line_error(run_cli(*args, cwd=runs))


@pytest.mark.parametrize(
    "run, kwargs, expected",
    [
        ("cart", {"out": "cart.png"}, "out='cart.png': replays are written as .gif"),
        ("cart", {"seed": -1}, "seed=-1: must be >= 0"),
        ("cart", {"fps": 0.0}, "fps=0.0: must be >= 1"),
        ("cart", {"fps": 51}, "fps=51: must be <= 50"),
        ("cart", {"seed": 1.0}, "seed=1.0: must be an integer"),
        ("fake", {}, "fake_envs:Counter-v0 does not render rgb_array frames"),
    ],
)
def test_bad_replay_arguments(runs, tmp_path, run, kwargs, expected):
    kwargs = {"out": "x.gif", **kwargs}
    kwargs["out"] = tmp_path / kwargs["out"]
    with pytest.raises(UsageError) as error:
        replay.replay_gif(runs / "populations" / run, **kwargs)
    assert expected in str(error.value).replace(str(tmp_path) + "/", "")
    assert not list(tmp_path.iterdir())


def test_a_gif_that_cannot_be_written_whole_leaves_the_previous_one_intact(runs, tmp_path):
    out = tmp_path / "cart.gif"
    replay.replay_gif(runs / "populations" / "cart", out)
    before = out.read_bytes()
    assert len(before) > 20_000
    limit = file_size_limit(20_000)
    result = run_cli("replay", "cart", "--seed", "1", "--out", out, cwd=runs, preexec_fn=limit)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip() == f"evolve: error: --out {out}: cannot write: File too large"
    assert out.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["cart.gif"]  # no temp file left
