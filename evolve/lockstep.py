"""Many episodes stepped together: one call steps every live episode of a chunk.

Two implementations share one small interface (`reset`, `step`, `keep`):

- `CartPoleLockstep` drives gymnasium's numpy `CartPoleVectorEnv`. Each slot starts from exactly the
  state a single `CartPole` env reaches with `reset(seed=s)`, and finished slots are dropped from the
  vector state, so finished episodes stop costing work and results equal single-env episodes.
- `SubEnvLoop` steps a list of single envs, for every env without a vector version.

Slots are addressed by position; `keep(mask)` drops slots, preserving the order of the others.
"""

import traceback
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from evolve import envs
from evolve.envs import EnvInfo
from evolve.errors import EnvFault

Step = tuple[np.ndarray, np.ndarray, np.ndarray]


class Lockstep(Protocol):
    """A batch of episodes advanced together."""

    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        """Start one episode per seed; returns observations `(n, obs_dim)` float32."""
        ...

    def step(self, actions: np.ndarray) -> Step:
        """Step every live slot; returns observations, float64 rewards and done flags."""
        ...

    def keep(self, mask: np.ndarray) -> None:
        """Keep only the live slots where `mask` is True."""
        ...


def _fault(env_id: str, exc: Exception) -> EnvFault:
    return EnvFault(env_id, f"{type(exc).__name__}: {exc}", traceback.format_exc())


class SubEnvLoop:
    """Single envs stepped one after another; envs are built once and reused across chunks."""

    def __init__(self, make_env: Callable[[], gym.Env[Any, Any]], env_id: str, discrete: bool):
        self._make_env = make_env
        self._env_id = env_id
        self._discrete = discrete
        self._pool: list[gym.Env[Any, Any]] = []
        self._live: list[gym.Env[Any, Any]] = []

    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        """Reset the first len(seeds) envs of the pool (growing it as needed)."""
        try:
            while len(self._pool) < len(seeds):
                self._pool.append(self._make_env())
            self._live = self._pool[: len(seeds)]
            obs = [
                env.reset(seed=int(seed))[0] for env, seed in zip(self._live, seeds, strict=True)
            ]
        except Exception as exc:
            raise _fault(self._env_id, exc) from exc
        return np.asarray(obs, dtype=np.float32).reshape(len(seeds), -1)

    def step(self, actions: np.ndarray) -> Step:
        """Step each live env with its action."""
        n = len(self._live)
        rewards = np.empty(n, dtype=np.float64)
        done = np.empty(n, dtype=bool)
        obs = []
        try:
            for i, env in enumerate(self._live):
                action = int(actions[i]) if self._discrete else actions[i]
                o, r, terminated, truncated, _ = env.step(action)
                obs.append(o)
                rewards[i] = r
                done[i] = terminated or truncated
        except Exception as exc:
            raise _fault(self._env_id, exc) from exc
        return np.asarray(obs, dtype=np.float32).reshape(n, -1), rewards, done

    def keep(self, mask: np.ndarray) -> None:
        """Drop the envs of finished slots from the live list."""
        self._live = [env for env, m in zip(self._live, mask, strict=True) if m]

    def close(self) -> None:
        """Close every env of the pool."""
        for env in self._pool:
            env.close()


class CartPoleLockstep:
    """gymnasium's `CartPoleVectorEnv`, seeded per slot, with finished slots compacted away."""

    def __init__(self, info: EnvInfo, max_episode_steps: int):
        self._env_id = info.id
        self._single: Any = gym.make(info.id, disable_env_checker=True, **info.kwargs).unwrapped
        vec = gym.make_vec(
            info.id,
            num_envs=1,
            vectorization_mode="vector_entry_point",
            max_episode_steps=max_episode_steps,
            **info.kwargs,
        )
        self._vec: Any = vec.unwrapped
        self._vec.reset(seed=0)

    def _start_state(self, seed: int) -> np.ndarray:
        """The state a single CartPole env is in after `reset(seed=seed)`."""
        self._single.reset(seed=seed)
        return np.array(self._single.state, dtype=np.float64)

    def _resize(self, state: np.ndarray, steps: np.ndarray) -> None:
        vec = self._vec
        vec.state = np.ascontiguousarray(state)
        vec.steps = steps
        vec.num_envs = state.shape[1]
        vec.prev_done = np.zeros(vec.num_envs, dtype=np.bool_)
        single = vec.single_action_space  # batch_space would deep-copy its generator every time
        n = vec.num_envs
        vec.action_space = gym.spaces.MultiDiscrete(
            np.full(n, single.n), start=np.full(n, single.start)
        )

    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        """Set each slot to the start state of its seed."""
        try:
            starts = {int(s): self._start_state(int(s)) for s in set(seeds)}
            state = np.stack([starts[int(s)] for s in seeds], axis=1)
        except Exception as exc:
            raise _fault(self._env_id, exc) from exc
        self._resize(state, np.zeros(len(seeds), dtype=np.int32))
        return state.T.astype(np.float32)

    def step(self, actions: np.ndarray) -> Step:
        """One vectorised step of every live slot."""
        try:
            obs, rewards, terminated, truncated, _ = self._vec.step(actions)
        except Exception as exc:
            raise _fault(self._env_id, exc) from exc
        return obs, rewards.astype(np.float64), terminated | truncated

    def keep(self, mask: np.ndarray) -> None:
        """Remove finished slots from the vector state."""
        self._resize(self._vec.state[:, mask], self._vec.steps[mask])

    def close(self) -> None:
        """Close both envs."""
        self._single.close()
        self._vec.close()


def open_lockstep(info: EnvInfo, max_episode_steps: int, use_vector_env: bool) -> Lockstep:
    """The fastest lockstep implementation for this env."""
    if use_vector_env and info.has_cartpole_vector:
        return CartPoleLockstep(info, max_episode_steps)
    discrete = isinstance(info.action_space, gym.spaces.Discrete)
    return SubEnvLoop(lambda: envs.make(info, max_episode_steps), info.id, discrete)
