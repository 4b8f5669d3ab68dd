"""Lockstep rollouts: P individuals x E episodes, one forward pass per step for every live episode.

Slot `p * E + e` is individual p's episode e; every individual plays the same E episode seeds
(common random numbers). An episode stops costing env work as soon as it ends; an individual leaves
the forward pass once all its episodes have ended. An individual whose observation, reward or
network output is NaN or inf is marked failed and stopped.
"""

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from evolve.lockstep import Lockstep


class Actor(Protocol):
    """A stack of policies acting on `(P, E, obs_dim)` observations."""

    n: int

    def act(self, obs: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray]:
        """Actions `(P, E, ...)` and a `(P, E)` mask of finite network outputs."""
        ...

    def subset(self, rows: np.ndarray) -> "Actor":
        """The actor restricted to some rows."""
        ...


@dataclass
class Trajectory:
    """One recorded episode: what the policy saw, did and got at each step."""

    individual: int  # row in the rollout
    episode: int  # index among the rollout's seeds (addresses the sampling noise, with the step)
    obs: np.ndarray  # (T, obs_dim) float32, the observation each action answered
    actions: np.ndarray  # (T,) or (T, k): the env actions
    rewards: np.ndarray  # (T,) float64


@dataclass
class Episodes:
    """Outcome of a lockstep rollout.

    Attributes:
        returns: `(P, E)` float64 undiscounted returns.
        lengths: `(P, E)` real transitions per episode.
        failed: `(P,)` True where a NaN/inf stopped the individual.
        reasons: what failed each failed individual, by row.
        trajectories: with `record=True`, every episode, individual-major.
    """

    returns: np.ndarray
    lengths: np.ndarray
    failed: np.ndarray
    reasons: dict[int, str] = field(default_factory=dict)
    trajectories: list[Trajectory] = field(default_factory=list)


class _Recorder:
    """Collects live slots' steps; splits them into per-episode trajectories at the end."""

    def __init__(self) -> None:
        self.slots: list[np.ndarray] = []
        self.obs: list[np.ndarray] = []
        self.actions: list[np.ndarray] = []
        self.rewards: list[np.ndarray] = []

    def add(
        self, slots: np.ndarray, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray
    ) -> None:
        self.slots.append(slots)
        self.obs.append(obs)
        self.actions.append(actions)
        self.rewards.append(rewards)

    def trajectories(self, n_ind: int, n_ep: int) -> list[Trajectory]:
        if not self.slots:
            return []
        slots = np.concatenate(self.slots)
        order = np.argsort(slots, kind="stable")  # steps were added in time order
        splits = np.cumsum(np.bincount(slots, minlength=n_ind * n_ep))[:-1]
        obs, actions, rewards = (
            np.split(np.concatenate(x)[order], splits)
            for x in (self.obs, self.actions, self.rewards)
        )
        return [
            Trajectory(slot // n_ep, slot % n_ep, obs[slot], actions[slot], rewards[slot])
            for slot in range(n_ind * n_ep)
        ]


def play(actor: Actor, lockstep: Lockstep, seeds: Sequence[int], record: bool = False) -> Episodes:
    """Play `len(seeds)` episodes for each of the actor's individuals, all in lockstep.

    With `record`, every step's observation, action and reward is kept (for policy gradients).
    """
    n_ind, n_ep = actor.n, len(seeds)
    obs = lockstep.reset([s for _ in range(n_ind) for s in seeds])
    grid = obs.reshape(n_ind, n_ep, -1).copy()
    returns = np.zeros((n_ind, n_ep), dtype=np.float64)
    lengths = np.zeros((n_ind, n_ep), dtype=np.int64)
    failed = np.zeros(n_ind, dtype=bool)
    reasons: dict[int, str] = {}
    alive = np.ones((n_ind, n_ep), dtype=bool)  # by population row
    rows = np.arange(n_ind)  # population row of each grid row
    slots = np.arange(n_ind * n_ep)  # population slot of each live lockstep slot
    recorder = _Recorder() if record else None

    def fail(bad_slots: np.ndarray, what: str, step: int) -> None:
        for slot in bad_slots:
            row = int(slot) // n_ep
            if not failed[row]:
                failed[row] = True
                reasons[row] = f"{what} at step {step} of episode {int(slot) % n_ep}"

    def end(finished: np.ndarray) -> None:
        nonlocal slots
        if finished.any():
            alive.flat[slots[finished]] = False
            lockstep.keep(~finished)
            slots = slots[~finished]

    fail(slots[~np.isfinite(obs).all(axis=1)], "NaN/inf in the observation", 0)
    end(failed[slots // n_ep])
    step = 0
    while slots.size:
        live = alive[rows]
        keep = live.any(axis=1)
        if not keep.all():
            actor, grid, rows = actor.subset(np.flatnonzero(keep)), grid[keep], rows[keep]
            live = live[keep]
        actions, finite = actor.act(grid, step)
        fail(slots[~finite[live]], "NaN/inf in the policy output", step)
        end(failed[slots // n_ep])
        if not slots.size:
            break
        live = alive[rows]
        live_actions = actions[live]
        if recorder is not None:
            seen = grid[live]
        obs, rewards, done = lockstep.step(live_actions)
        if recorder is not None:
            recorder.add(slots, seen, live_actions, rewards)
        step += 1
        returns.flat[slots] += rewards
        lengths.flat[slots] += 1
        fail(slots[~np.isfinite(obs).all(axis=1)], "NaN/inf in the observation", step)
        fail(slots[~np.isfinite(rewards)], "NaN/inf in the reward", step)
        grid[live] = obs
        end(done | failed[slots // n_ep])
    trajectories = recorder.trajectories(n_ind, n_ep) if recorder is not None else []
    return Episodes(returns, lengths, failed, reasons, trajectories)
