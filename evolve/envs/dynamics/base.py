"""The part every env's own dynamics shares: start states, the time limit, dropping slots.

An env's dynamics hold the state of every live slot as a `(k, n)` array (one row per state
variable, one column per slot) and advance all slots with one numpy operation per term of the
env's equations. Each slot starts from exactly the state gymnasium's own env reaches with
`reset(seed=s)` (it is read off an instance of that env), and every operation is the one the
env's `step` applies to its scalars, in the same order and at the same precision, so that states,
observations and rewards are bit-identical to gymnasium's, step by step (`tests/test_dynamics.py`).

Two things differ between numpy scalars and arrays and are followed on purpose:
- `x ** 2` on a numpy scalar calls the C library's `pow`, which is not always the correctly
  rounded `x * x` that `np.square` computes, and numpy's array kernel for `np.power` is not that
  `pow` on every CPU: `powers.pow2` computes the scalar's bits on arrays, on every CPU.
- Python floats that come out of `math` functions, `min`/`max` or `if` assignments meet numpy
  values as "weak" scalars (NEP 50): cast to the numpy value's dtype first. Each env's module says
  where that happens.

Every other operation the dynamics use (`+ - * /`, `sin`, `cos`, `%`, `minimum`, `maximum`,
comparisons, casts) gives the same bits on an array as on a numpy scalar, whatever numpy's
kernels for the CPU (`tests/test_dynamics.py` checks each, and runs again with AVX-512 off).
"""

from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from evolve.envs.spec import EnvInfo
from evolve.errors import EnvFault

Step = tuple[np.ndarray, np.ndarray, np.ndarray]


class Dynamics:
    """Episodes of one env, all stepped together by evolve's own arithmetic.

    Subclasses name the gymnasium env they reproduce (`ENTRY_POINT`) and the keyword arguments
    whose effect they follow (`PARAMETERS`), read their constants off the unwrapped env
    (`self._constants`, and `configure` for what is derived from them), and implement `advance`.
    All live slots have played the same number of steps (every `reset` starts them all, every
    `step` steps them all), so the time limit is one count.

    Bounded: for finite actions every state stays finite, so a rollout need not check the values.
    """

    ENTRY_POINT: ClassVar[str]
    PARAMETERS: ClassVar[frozenset[str]] = frozenset()
    bounded = True

    def __init__(self, info: EnvInfo, max_episode_steps: int) -> None:
        self._env_id = info.id
        self._limit = max_episode_steps
        self._elapsed = 0
        self._env: Any = gym.make(info.id, disable_env_checker=True, **info.kwargs).unwrapped
        self._constants: Any = self._env  # its attributes are the constants of the dynamics
        self.state = np.empty((0, 0))
        self.terminated = np.zeros(0, dtype=bool)  # of the last step: ended by the env itself
        self.configure(self._env)

    def configure(self, env: Any) -> None:
        """Derive what the dynamics need beyond the env's own attributes (`self._constants`)."""

    def advance(self, actions: np.ndarray) -> Step:
        """Step `self.state`; returns float32 observations, float64 rewards, terminations."""
        raise NotImplementedError

    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        """Start each slot where gymnasium's env starts for its seed; their observations."""
        try:
            starts = {}
            for seed in set(seeds):
                obs, _ = self._env.reset(seed=int(seed))
                starts[seed] = (np.array(self._env.state), np.asarray(obs, dtype=np.float32))
        except Exception as exc:
            raise EnvFault.raised(self._env_id, exc) from exc
        self.state = np.stack([starts[s][0] for s in seeds], axis=1)
        self._elapsed = 0
        return np.stack([starts[s][1] for s in seeds]).reshape(len(seeds), -1)

    def step(self, actions: np.ndarray) -> Step:
        """Step every live slot; episodes at the time limit are done (truncated)."""
        obs, rewards, done = self.advance(actions)
        self.terminated = done
        self._elapsed += 1
        if self._elapsed >= self._limit:
            done = np.ones_like(done)
        return obs, rewards, done

    def keep(self, mask: np.ndarray) -> None:
        """Keep only the slots where `mask` is True."""
        self.state = self.state.compress(mask, axis=1)

    def close(self) -> None:
        """Close the env the start states come from."""
        self._env.close()
