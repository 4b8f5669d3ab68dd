"""Small envs with known faults, registered for tests (`--env fake_envs:Name-v0`)."""

import ctypes
import faulthandler
import os
import signal
import time
from typing import Any

import gymnasium as gym
import numpy as np


class Counter(gym.Env[np.ndarray, Any]):
    """Observation = [t, last action]; reward 1 per step; episodes of `length` steps.

    `nan_at`: from that step on, the observation is NaN when the last action was 1.
    `raise_at`: step raises RuntimeError at that step.
    """

    def __init__(
        self,
        length: int = 20,
        nan_at: int | None = None,
        raise_at: int | None = None,
        action_space: gym.Space[Any] | None = None,
        observation_space: gym.Space[Any] | None = None,
        reward: float = 1.0,
    ):
        self.observation_space = observation_space or gym.spaces.Box(
            -np.inf, np.inf, (2,), np.float32
        )
        self.action_space = action_space or gym.spaces.Discrete(2)
        self.length, self.nan_at, self.raise_at = length, nan_at, raise_at
        self.reward = reward
        self.t = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.t = 0
        return np.array([0.0, float(self.np_random.random())], dtype=np.float32), {}

    def step(self, action: Any):
        self.t += 1
        if self.raise_at is not None and self.t >= self.raise_at:
            raise RuntimeError("boom in step")
        obs = np.array(
            [self.t / self.length, float(np.asarray(action).ravel()[0])], dtype=np.float32
        )
        if (
            self.nan_at is not None
            and self.t >= self.nan_at
            and int(np.asarray(action).ravel()[0]) == 1
        ):
            obs[0] = np.nan
        return obs, self.reward, self.t >= self.length, False, {}


gym.register("Counter-v0", entry_point=Counter, max_episode_steps=50)
gym.register("NaNLate-v0", entry_point=Counter, kwargs={"nan_at": 12}, max_episode_steps=50)
gym.register("Raising-v0", entry_point=Counter, kwargs={"raise_at": 3}, max_episode_steps=50)
gym.register("Overflowing-v0", entry_point=Counter, kwargs={"reward": 1e308}, max_episode_steps=50)
# Each episode's return is 1e308, finite; the sum of two is not.
gym.register("HugeReturns-v0", entry_point=Counter, kwargs={"reward": 5e306}, max_episode_steps=50)
gym.register(
    "DictObs-v0",
    entry_point=Counter,
    max_episode_steps=50,
    kwargs={"observation_space": gym.spaces.Dict({"a": gym.spaces.Discrete(2)})},
)
gym.register(
    "EmptyObs-v0",
    entry_point=Counter,
    max_episode_steps=50,
    kwargs={"observation_space": gym.spaces.Box(-1.0, 1.0, (0,), np.float32)},
)
gym.register(
    "MultiBinaryAct-v0",
    entry_point=Counter,
    max_episode_steps=50,
    kwargs={"action_space": gym.spaces.MultiBinary(3)},
)


class Faulty(Counter):
    """Counter that kills, segfaults or hangs the process stepping it, at step `at`.

    With `marker` set, only the first process to get there faults (it creates the marker file);
    without, every attempt faults.
    """

    def __init__(self, mode: str = "kill", at: int = 5, marker: str | None = None):
        super().__init__(length=20)
        self.mode, self.at, self.marker = mode, at, marker

    def step(self, action: Any):
        if self.t + 1 == self.at and self._first():
            if self.mode == "kill":
                os.kill(os.getpid(), signal.SIGKILL)
            elif self.mode == "segv":
                faulthandler.disable()  # a worker forked from pytest: no dump of its stack
                ctypes.string_at(0)
            elif self.mode == "hang":
                time.sleep(3600)
        return super().step(action)

    def _first(self) -> bool:
        if self.marker is None:
            return True
        try:
            os.close(os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return False
        return True


gym.register("Faulty-v0", entry_point=Faulty, max_episode_steps=50)


class BadValues(Counter):
    """Counter whose step `at` returns a value evolve cannot use, by `mode`.

    `shape`: a 3-vector observation; `text`: an observation of strings; `vector_reward`: a
    reward of shape (2,); `text_reward`: the reward "1"; `huge_int_reward`: 10**400.
    """

    def __init__(self, mode: str = "shape", at: int = 3):
        super().__init__(length=20)
        self.mode, self.at = mode, at

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = super().step(action)
        if self.t >= self.at:
            bad: dict[str, tuple[Any, Any]] = {
                "shape": (np.zeros(3, dtype=np.float32), reward),
                "text": (np.array(["a", "b"]), reward),
                "vector_reward": (obs, np.ones(2)),
                "text_reward": (obs, "1"),
                "huge_int_reward": (obs, 10**400),
            }
            obs, reward = bad[self.mode]
        return obs, reward, terminated, truncated, info


gym.register("BadValues-v0", entry_point=BadValues, max_episode_steps=50)


class Sleepy(Counter):
    """Counter that sleeps `delay` seconds a step while the file `marker` exists.

    Generations become slow on demand, without changing a single result.
    """

    def __init__(self, marker: str = "", delay: float = 0.2):
        super().__init__(length=20)
        self.marker, self.delay = marker, delay

    def step(self, action: Any):
        if self.marker and os.path.exists(self.marker):
            time.sleep(self.delay)
        return super().step(action)


gym.register("Sleepy-v0", entry_point=Sleepy, max_episode_steps=50)


class Offset(Counter):
    """Counter whose first coordinate, float64, is shifted by `offset`: [offset + t / length, a].

    Offset 1e8 varies by 1 around 1e8 (float32 would hold it as a constant); offset 1e200 is
    finite in float64 only.
    """

    def __init__(self, offset: float = 1e8):
        super().__init__(length=20)
        self.offset = offset
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = super().reset(seed=seed, options=options)
        return self._shifted(obs), info

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = super().step(action)
        return self._shifted(obs), reward, terminated, truncated, info

    def _shifted(self, obs: np.ndarray) -> np.ndarray:
        shifted = obs.astype(np.float64)
        shifted[0] += self.offset
        return shifted


gym.register("Offset-v0", entry_point=Offset, max_episode_steps=50)
gym.register("HugeObs-v0", entry_point=Offset, kwargs={"offset": 1e200}, max_episode_steps=50)
