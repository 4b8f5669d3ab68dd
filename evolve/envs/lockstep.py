"""Many episodes stepped together: one call steps every live episode of a chunk.

Two implementations share one small interface (`reset`, `step`, `keep`):

- `CartPoleLockstep` drives gymnasium's numpy `CartPoleVectorEnv`. Each slot starts from exactly the
  state a single `CartPole` env reaches with `reset(seed=s)`, and finished slots are dropped from the
  vector state, so finished episodes stop costing work and results equal single-env episodes.
  Since no slot ever autoresets, the env's per-step costs that serve autoreset and its generic
  action check are trimmed (see `_NoEmptyDraws`, `_SlotActions`): the dynamics are the env's own.
- `SubEnvLoop` steps a list of single envs, for every env without a vector version: the envs
  inside gymnasium's `TimeLimit` and `OrderEnforcing`, whose work it does itself where they do
  nothing else (see `_direct_step`).

Slots are addressed by position; `keep(mask)` drops slots, preserving the order of the others.
"""

import traceback
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import OrderEnforcing, TimeLimit

from evolve import envs
from evolve.envs import EnvInfo, checks
from evolve.errors import EnvFault

Step = tuple[np.ndarray, np.ndarray, np.ndarray]


class Lockstep(Protocol):
    """A batch of episodes advanced together.

    `bounded` is True when observations and rewards are finite by construction, so a rollout
    need not check them at every step.
    """

    bounded: bool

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


def _direct_step(env: gym.Env[Any, Any]) -> tuple[Callable[[Any], Any], int | None] | None:
    """The innermost env's `step` and the time limit, if the wrappers around it do nothing else.

    `gym.make(..., disable_env_checker=True)` wraps an env in `OrderEnforcing`, whose `step` only
    refuses to run before the first `reset`, and with a time limit in `TimeLimit`, whose `step`
    only counts the episode's steps and sets `truncated` once they reach the limit. Both pass the
    action, and the env's answer, through untouched; so stepping the innermost env and applying
    the limit in the loop gives the same values, three Python calls fewer per step. Any other
    wrapper (the env checker, a spec's own wrappers, subclasses of these two): None.
    """
    limit = None
    if type(env) is TimeLimit:
        limit = env._max_episode_steps
        if not isinstance(limit, int):
            return None
        env = env.env
    if type(env) is OrderEnforcing:
        env = env.env
    if isinstance(env, gym.Wrapper):
        return None
    return env.step, limit


class SubEnvLoop:
    """Single envs stepped one after another; envs are built once and reused across chunks.

    Every live env was reset by the same `reset` and has been stepped by every `step` since, so
    all have played the same number of steps: where `_direct_step` finds the env's wrappers
    inert, the innermost envs are stepped and this loop ends every episode at the time limit
    itself, exactly as `TimeLimit` would.
    """

    bounded = False  # any env: a rollout checks what it returns

    def __init__(
        self,
        make_env: Callable[[], gym.Env[Any, Any]],
        env_id: str,
        discrete: bool,
        reuse: bool = True,
    ):
        self._make_env = make_env
        self._env_id = env_id
        self._discrete = discrete
        self._reuse = reuse  # False: a fresh env for every episode (see `EnvInfo.reusable`)
        self._pool: list[gym.Env[Any, Any]] = []
        self._direct: list[tuple[Callable[[Any], Any], int | None] | None] = []
        self._steps: list[Callable[[Any], Any]] = []  # the step of each live env
        self._limit: int | None = None  # the live episodes' time limit, where the loop applies it
        self._elapsed = 0  # steps since the reset

    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        """Reset the first len(seeds) envs of the pool (growing it as needed)."""
        n = len(seeds)
        try:
            if not self._reuse:
                self.close()
                self._pool.clear()
                self._direct.clear()
            while len(self._pool) < n:
                env = self._make_env()
                self._pool.append(env)
                self._direct.append(_direct_step(env))
            live, direct = self._pool[:n], self._direct[:n]
            limits = {d[1] for d in direct if d is not None}
            if None not in direct and len(limits) <= 1:
                self._steps = [d[0] for d in direct if d is not None]
                self._limit = limits.pop() if limits else None
            else:  # through the wrappers (never the case for envs of one `make`)
                self._steps = [env.step for env in live]
                self._limit = None
            self._elapsed = 0
            obs = [env.reset(seed=int(seed))[0] for env, seed in zip(live, seeds, strict=True)]
        except Exception as exc:
            raise _fault(self._env_id, exc) from exc
        return checks.observations(self._env_id, live[0].observation_space, obs)

    def step(self, actions: np.ndarray) -> Step:
        """Step each live env with its action."""
        # Python ints for Discrete actions (one `tolist`), the rows of the array for Box actions.
        chosen = actions.tolist() if self._discrete else list(actions)
        obs, rewards, done = [], [], []
        try:
            for step, action in zip(self._steps, chosen, strict=True):
                o, r, terminated, truncated, _ = step(action)
                obs.append(o)
                rewards.append(r)
                done.append(terminated or truncated)
        except Exception as exc:
            raise _fault(self._env_id, exc) from exc
        finished = np.array(done, dtype=bool)
        self._elapsed += 1
        if self._limit is not None and self._elapsed >= self._limit:
            finished[:] = True  # `TimeLimit`'s truncation
        space = self._pool[0].observation_space
        return (
            checks.observations(self._env_id, space, obs),
            checks.rewards(self._env_id, rewards),
            finished,
        )

    def keep(self, mask: np.ndarray) -> None:
        """Drop the envs of finished slots from the live list."""
        self._steps = [step for step, m in zip(self._steps, mask, strict=True) if m]

    def close(self) -> None:
        """Close every env of the pool."""
        for env in self._pool:
            env.close()


class _SlotActions(gym.spaces.Space[np.ndarray]):
    """The live slots' action space, as far as `CartPoleVectorEnv.step`'s assertion goes.

    `contains` accepts exactly the arrays `batch_space(Discrete(n, start), slots)` (a
    `MultiDiscrete`) accepts, in two reductions instead of five numpy calls, and the space costs
    nothing to build, which matters since every finished slot changes the batch size.
    """

    def __init__(self, slots: int, n: int, start: int) -> None:
        super().__init__((slots,), np.int64)
        self._low, self._high = start, start + n - 1

    def contains(self, x: Any) -> bool:
        """Whether `x` is an integer array of the batch's shape with every entry a valid action."""
        if not isinstance(x, np.ndarray):
            if not isinstance(x, Sequence):
                return False
            x = np.array(x)
        return bool(
            x.shape == self.shape
            and np.can_cast(x.dtype, np.int64)
            and (
                x.size == 0
                or (self._low <= np.minimum.reduce(x) and np.maximum.reduce(x) <= self._high)
            )
        )


class _NoEmptyDraws:
    """The vector env's generator, answering empty draws without calling it.

    Every `CartPoleVectorEnv.step` draws the start states of the slots that finished on the
    previous step, `uniform(size=(4, 0))` here since finished slots are dropped first; such an
    empty draw consumes no randomness, and this answers it at once. Any other draw is the
    generator's.
    """

    def __init__(self, generator: np.random.Generator) -> None:
        self._generator = generator

    def uniform(self, low: float = 0.0, high: float = 1.0, size: Any = None) -> Any:
        """An empty float64 array for an empty `size`, else `Generator.uniform`."""
        if isinstance(size, tuple) and 0 in size:
            return np.empty(size)
        return self._generator.uniform(low, high, size)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._generator, name)


class CartPoleLockstep:
    """gymnasium's `CartPoleVectorEnv`, seeded per slot, with finished slots compacted away.

    Bounded: the dynamics' constants are fixed and every episode ends within a few steps of the
    state leaving its box, so no observation or reward can be NaN or inf.
    """

    bounded = True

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
        unwrapped: Any = vec.unwrapped
        unwrapped.reset(seed=0)
        unwrapped.np_random = _NoEmptyDraws(unwrapped.np_random)
        single = unwrapped.single_action_space
        self._n_actions, self._first_action = int(single.n), int(single.start)
        self._vec: Any = unwrapped

    def _start_state(self, seed: int) -> np.ndarray:
        """The state a single CartPole env is in after `reset(seed=seed)`."""
        self._single.reset(seed=seed)
        return np.array(self._single.state, dtype=np.float64)

    def _resize(self, state: np.ndarray, steps: np.ndarray) -> None:
        vec = self._vec
        vec.state = np.ascontiguousarray(state)
        vec.steps = steps
        vec.num_envs = state.shape[1]
        n = vec.num_envs
        vec.prev_done = np.zeros(n, dtype=np.bool_)
        vec.action_space = _SlotActions(n, self._n_actions, self._first_action)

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
        self._resize(self._vec.state.compress(mask, axis=1), self._vec.steps[mask])

    def close(self) -> None:
        """Close both envs."""
        self._single.close()
        self._vec.close()


def open_lockstep(info: EnvInfo, max_episode_steps: int, use_vector_env: bool) -> Lockstep:
    """The fastest lockstep implementation for this env."""
    if use_vector_env and info.has_cartpole_vector:
        return CartPoleLockstep(info, max_episode_steps)
    discrete = isinstance(info.action_space, gym.spaces.Discrete)
    return SubEnvLoop(
        lambda: envs.make(info, max_episode_steps), info.id, discrete, reuse=info.reusable
    )
