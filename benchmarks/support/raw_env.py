"""The raw env beside evolve: whether its package is installed, and its own step rate.

The raw rate replays evolve's own episodes: each recorded episode's reset seed and actions, fed to
one env per process (no policy, no batching, nothing but `reset` and `step`), so the raw env
plays the same steps and resets evolve played.
"""

import importlib.util
import multiprocessing
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from evolve import envs
from evolve.envs import EnvInfo
from evolve.evaluation import Evaluation
from evolve.evaluation.rollout import Seeds


def missing_package(module: str | None, extra: str) -> str | None:
    """Why an env cannot run here (its package `module` is not installed), or None."""
    if module is None or importlib.util.find_spec(module) is not None:
        return None
    return f"skipped: {extra} is not installed (pip install '.[{extra}]')"


@dataclass(frozen=True)
class Replay:
    """One episode to play again: its reset seed and its actions, as the env's `step` takes them."""

    seed: int
    actions: list[Any]


def replays(evaluation: Evaluation, seeds: Seeds, discrete: bool) -> list[Replay]:
    """The recorded episodes of an evaluation (made with `PlayOptions(record=True)`).

    `seeds` are the evaluation's: E shared ones, or a `(P, E)` row per individual. Discrete
    actions become Python ints, Box actions the rows of their float32 array: what evolve's
    `SubEnvLoop` passes to `step`.
    """
    rows = seeds if isinstance(seeds, np.ndarray) and seeds.ndim == 2 else None
    return [
        Replay(
            int(seeds[t.episode] if rows is None else rows[t.individual, t.episode]),
            t.actions.tolist() if discrete else list(t.actions),
        )
        for t in evaluation.trajectories
    ]


def play_back(env: gym.Env[Any, Any], episodes: Sequence[Replay]) -> int:
    """Reset `env` with each episode's seed and step it with its actions until it ends.

    Returns the steps played (the recorded ones, unless the env does not reproduce an episode).
    """
    steps = 0
    step = env.step
    for episode in episodes:
        env.reset(seed=episode.seed)
        for action in episode.actions:
            steps += 1
            _, _, terminated, truncated, _ = step(action)
            if terminated or truncated:
                break
    return steps


_replaying: tuple[gym.Env[Any, Any], Sequence[Replay]] | None = None  # in a `RawPool` process


def _start(info: EnvInfo, max_episode_steps: int, episodes: Sequence[Replay]) -> None:
    global _replaying
    _replaying = (envs.make(info, max_episode_steps), episodes)


def _play_back_times(times: int) -> int:
    if _replaying is None:
        raise RuntimeError("not a RawPool process")
    env, episodes = _replaying
    return sum(play_back(env, episodes) for _ in range(times))


class RawPool:
    """Processes that each replay the episodes on their own env, one at a time or together.

    Forked with the episodes (nothing is pickled per measurement); each makes its env as evolve's
    `SubEnvLoop` does, with `evolve.envs.make`, before any measurement.
    """

    def __init__(
        self, info: EnvInfo, max_episode_steps: int, episodes: Sequence[Replay], processes: int
    ) -> None:
        context = multiprocessing.get_context("fork")
        self._pool = context.Pool(processes, _start, (info, max_episode_steps, episodes))
        self._pool.map(_play_back_times, [1] * processes, chunksize=1)  # warm up

    def rate(self, processes: int, times: int) -> float:
        """Env steps per second of `processes` processes each replaying the episodes `times` times."""
        start = time.perf_counter()
        steps = sum(self._pool.map(_play_back_times, [times] * processes, chunksize=1))
        return steps / (time.perf_counter() - start)

    def close(self) -> None:
        """Stop the processes."""
        self._pool.terminate()
        self._pool.join()
