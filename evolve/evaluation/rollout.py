"""Lockstep rollouts: P individuals x E episodes, one forward pass per step for every live episode.

Slot `p * E + e` is individual p's episode e; every individual plays the same E episode seeds
(common random numbers), unless each is given its own row of seeds (`evaluation.starts` other
than "shared", or a held-out evaluation cut into blocks of episodes). An episode stops costing
env work as soon as it ends; an individual leaves the forward pass once all its episodes have
ended. An individual whose observation, reward or
network output is NaN or inf, or whose return overflows, is marked failed and stopped. With an
observation filter, the policy sees (and a recording keeps) filtered observations; with
`obs_stats`, the raw observations each policy saw are summed up per individual (their
`Moments`), for the running normalisation statistics. Observations stay in the lockstep's dtype
(float64 for an env whose space is float64) until the filter or the policy's float32 input.
"""

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from evolve.envs.lockstep import Lockstep
from evolve.policies.base import Actor
from evolve.policies.normalization import Moments, merged

Seeds = Sequence[int] | np.ndarray
"""Env reset seeds: E shared by every individual, or a `(P, E)` array, each individual's own."""


@dataclass
class Trajectory:
    """One recorded episode: what the policy saw, did and got at each step, and how it ended.

    `terminated` is True where the env ended the episode (a terminal state), False where the
    time limit truncated it (or a failure stopped it); `final_obs` is what the policy would have
    seen next, `(obs_dim,)` float32 (a value method bootstraps from it after a truncation), None
    for an episode stopped before its first step.
    """

    individual: int  # row in the rollout
    episode: int  # index among the rollout's seeds (addresses the sampling noise, with the step)
    obs: np.ndarray  # (T, obs_dim) float32, what the policy saw before each action
    actions: np.ndarray  # (T,) or (T, k): the env actions
    rewards: np.ndarray  # (T,) float64
    terminated: bool = False
    final_obs: np.ndarray | None = None


class _FlooredReturns:
    """The returns of the rewards raised to a floor (what the algorithm learns from), by slot.

    Like the returns themselves: the live slots' running sums in lockstep order, filed under
    their slot, `(P, E)`, as each ends.
    """

    def __init__(self, floor: float, n_ind: int, n_ep: int) -> None:
        self.floor = floor
        self.running = np.zeros(n_ind * n_ep, dtype=np.float64)
        self.returns = np.zeros((n_ind, n_ep), dtype=np.float64)

    def add(self, rewards: np.ndarray) -> np.ndarray:
        """Add the live slots' rewards raised to the floor; returns those rewards."""
        floored = np.maximum(rewards, self.floor)
        self.running += floored
        return floored

    def end(self, done_slots: np.ndarray, finished: np.ndarray) -> None:
        """File the finished live slots' (a mask) returns, drop their running sums."""
        self.returns.flat[done_slots] = self.running[finished]
        self.running = self.running[~finished]


class _SlotSums:
    """Per-slot float64 sums of the observations the policy saw, added step by step.

    Each slot adds up the deviations of its observations from its first (the shift), and
    their squares: small numbers, whatever the observations' magnitude, so nothing cancels.
    The live slots' sums are kept in lockstep order, so that each step adds to them in place
    (no scatter); `end` files a finished slot's sums under its slot. Every live slot has been in
    every `add` so far (slots only ever leave), so a slot's count is the number of adds before
    it ended.
    """

    def __init__(self, slots: int, obs_dim: int) -> None:
        self.count = np.zeros(slots, dtype=np.int64)
        self.shift = np.zeros((slots, obs_dim))
        self.total = np.zeros((slots, obs_dim))
        self.squares = np.zeros((slots, obs_dim))
        self._adds = 0
        self._shift = np.zeros((slots, obs_dim))  # of the live slots, in lockstep order
        self._total = np.zeros((slots, obs_dim))
        self._squares = np.zeros((slots, obs_dim))

    def add(self, obs: np.ndarray) -> None:
        """Add the observations of every live slot, `(live, obs_dim)` in lockstep order."""
        if self._adds == 0:
            self._shift[...] = obs
        self._adds += 1
        deviation = np.subtract(obs, self._shift, dtype=np.float64)
        self._total += deviation
        self._squares += deviation * deviation

    def end(self, done_slots: np.ndarray, finished: np.ndarray) -> None:
        """File the finished live slots' sums (`finished`: a mask over the live slots)."""
        self.count[done_slots] = self._adds
        for filed, live in (
            (self.shift, self._shift),
            (self.total, self._total),
            (self.squares, self._squares),
        ):
            filed[done_slots] = live[finished]
        going = ~finished
        self._shift, self._total, self._squares = (
            a[going] for a in (self._shift, self._total, self._squares)
        )

    def per_individual(self, n_ind: int, failed: np.ndarray) -> Moments:
        """Each individual's episodes merged in episode order; empty for failed ones.

        A slot that ended before its first observation has sums of 0: mean and M2 0, as an empty
        group's are. Where the squares overflow (a spread beyond about 1e154), M2 is inf.
        """
        n = np.maximum(self.count, 1)[:, None]
        m2 = np.maximum(self.squares - self.total * (self.total / n), 0.0)
        slots = Moments(
            self.count, self.shift + self.total / n, np.where(np.isinf(self.squares), np.inf, m2)
        )
        n_ep = len(self.count) // n_ind
        moments = slots[0::n_ep]  # slot p * E + e: each individual's episode 0
        for episode in range(1, n_ep):
            moments = merged(moments, slots[episode::n_ep])
        kept = ~failed
        return Moments(
            moments.count * kept,
            np.where(kept[:, None], moments.mean, 0.0),
            np.where(kept[:, None], moments.m2, 0.0),
        )


@dataclass
class Episodes:
    """Outcome of a lockstep rollout.

    Attributes:
        returns: `(P, E)` float64 undiscounted returns.
        lengths: `(P, E)` real transitions per episode.
        failed: `(P,)` True where a NaN/inf stopped the individual.
        reasons: what failed each failed individual, by row.
        trajectories: with `record=True`, every episode, individual-major.
        obs_moments: with `obs_stats=True`, the moments of the observations each individual
            saw (`normalization.Moments`: `(P,)` counts, `(P, d)` means and M2s).
        learned_returns: with a `reward_floor`, `(P, E)` the returns of the rewards raised to
            it, what the algorithm learns from (None: the returns themselves).
    """

    returns: np.ndarray
    lengths: np.ndarray
    failed: np.ndarray
    reasons: dict[int, str] = field(default_factory=dict)
    trajectories: list[Trajectory] = field(default_factory=list)
    obs_moments: Moments | None = None
    learned_returns: np.ndarray | None = None


def _line_type(a: np.ndarray) -> np.dtype:
    """One line of a `(n, d)` array as a single opaque item."""
    return np.dtype((np.void, a.shape[1] * a.itemsize))


class _Recorder:
    """Collects live slots' steps; splits them into per-episode trajectories at the end."""

    def __init__(self) -> None:
        self.slots: list[np.ndarray] = []
        self.obs: list[np.ndarray] = []
        self.actions: list[np.ndarray] = []
        self.rewards: list[np.ndarray] = []
        self.ends: dict[int, tuple[bool, np.ndarray]] = {}  # slot -> (terminated, final obs)

    def add(
        self, slots: np.ndarray, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray
    ) -> None:
        self.slots.append(slots)
        self.obs.append(obs)
        self.actions.append(actions)
        self.rewards.append(rewards)

    def end(self, slots: np.ndarray, terminated: np.ndarray, final_obs: np.ndarray) -> None:
        """How the episodes of the finished slots ended, and what their policy would see next."""
        for slot, ended, obs in zip(slots.tolist(), terminated.tolist(), final_obs, strict=True):
            self.ends[slot] = (ended, obs)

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
        ends = self.ends
        return [
            Trajectory(
                slot // n_ep,
                slot % n_ep,
                obs[slot],
                actions[slot],
                rewards[slot],
                *ends.get(slot, (False, None)),
            )
            for slot in range(n_ind * n_ep)
        ]


def play(
    actor: Actor,
    lockstep: Lockstep,
    seeds: Seeds,
    record: bool = False,
    obs_filter: Callable[[np.ndarray], np.ndarray] | None = None,
    obs_stats: bool = False,
    reward_floor: float | None = None,
) -> Episodes:
    """Play `len(seeds)` episodes for each of the actor's individuals, all in lockstep.

    Args:
        actor: the stacked policies.
        lockstep: the envs, stepped together.
        seeds: one reset seed per episode, the same for every individual; or a `(P, E)` array,
            each individual's own.
        record: keep every step's observation, action and reward, and how each episode ended
            (for policy gradients).
        obs_filter: what the policies see of each observation, e.g. an `ObsFilter` (None: the
            observation itself, as float32).
        obs_stats: sum up the raw observations each individual's policy saw (`Moments`).
        reward_floor: a training-only transform: each reward the algorithm learns from is at
            least this (`Episodes.learned_returns`, and the recorded rewards); `returns` stay
            the env's own.

    """
    with np.errstate(over="ignore", invalid="ignore"):  # non-finite values are detected
        return _Batch(actor, lockstep, seeds, record, obs_filter, obs_stats, reward_floor).played()


class _Batch:
    """A lockstep batch of episodes as it plays: the loop (`played`) and its steps.

    Live slots are kept in lockstep order (`slots`: population slot `row * E + episode`, `running`:
    its return so far; `floored` keeps that of its rewards raised to the reward floor, if there
    is one). The actor's rows are the population rows still playing (`rows`); `grid` holds what each
    of its (row, episode) sees, `flat` is the same memory one line per (row, episode), and
    `lines` is the line of each live slot: `where` is `lines`, or None while line i is slot i
    (nothing ended since the actor last shrank).
    """

    def __init__(
        self,
        actor: Actor,
        lockstep: Lockstep,
        seeds: Seeds,
        record: bool,
        obs_filter: Callable[[np.ndarray], np.ndarray] | None,
        obs_stats: bool,
        reward_floor: float | None,
    ) -> None:
        self.actor, self.lockstep, self.obs_filter = actor, lockstep, obs_filter
        n_ind = self.n_ind = actor.n
        if isinstance(seeds, np.ndarray) and seeds.ndim == 2:
            n_ep = self.n_ep = seeds.shape[1]
            obs = lockstep.reset(seeds.ravel().tolist())
        else:
            n_ep = self.n_ep = len(seeds)
            obs = lockstep.reset([s for _ in range(n_ind) for s in seeds])
        self.sums = _SlotSums(n_ind * n_ep, obs.shape[1]) if obs_stats else None
        self.returns = np.zeros((n_ind, n_ep), dtype=np.float64)
        self.lengths = np.zeros((n_ind, n_ep), dtype=np.int64)
        self.failed = np.zeros(n_ind, dtype=bool)
        self.reasons: dict[int, str] = {}
        self.recorder = _Recorder() if record else None
        self.slots = np.arange(n_ind * n_ep)
        self.running = np.zeros(n_ind * n_ep, dtype=np.float64)
        self.floored = None if reward_floor is None else _FlooredReturns(reward_floor, n_ind, n_ep)
        self.alive = np.ones((n_ind, n_ep), dtype=bool)  # by population row
        self.rows = np.arange(n_ind)
        self.grid = obs.reshape(n_ind, n_ep, -1).copy()
        self.flat = self.grid.reshape(n_ind * n_ep, -1)
        self.line = _line_type(self.flat)
        self.flat_lines = self.flat.view(self.line)  # `(n, 1)` opaque items: one per line
        self.lines = np.arange(n_ind * n_ep)
        self.where: np.ndarray | None = None
        self.dropped = False  # slots ended since the last look for individuals with none left
        self.step = 0
        bad = ~np.isfinite(obs).all(axis=1)
        if bad.any():
            self.fail(bad, "NaN/inf in the observation")
            self.end(self.failed[self.slots // n_ep])
        if self.sums is not None:
            self.sums.add(obs[self.slots])  # the reset's rows are in slot order

    def played(self) -> Episodes:
        """The lockstep loop: act, step the envs, check what came back, see it, end what finished."""
        while self.slots.size:
            self.leave_spent_individuals()
            actions = self.act()
            if actions is None:
                break
            obs, rewards, done = self.step_envs(actions)
            failures = self.check(obs, rewards)
            self.see(obs)
            self.end_episodes(done, failures, obs)
        return self.episodes()

    def leave_spent_individuals(self) -> None:
        """Take the individuals with no episode left out of the forward pass."""
        if not self.dropped:
            return
        self.dropped = False
        keep = self.alive[self.rows].any(axis=1)
        if keep.all():
            return
        kept = np.flatnonzero(keep)
        self.actor, self.grid, self.rows = self.actor.subset(kept), self.grid[kept], self.rows[kept]
        n_ep, slots = self.n_ep, self.slots
        self.flat = self.grid.reshape(len(self.rows) * n_ep, -1)
        self.flat_lines = self.flat.view(self.line)
        self.lines = np.searchsorted(self.rows, slots // n_ep) * n_ep + slots % n_ep
        self.where = None if slots.size == self.flat.shape[0] else self.lines

    def act(self) -> np.ndarray | None:
        """The live slots' actions, failing the individuals whose output is not finite.

        None once no slot is left.
        """
        actions, finite = self.actor.act(self.seen(self.grid), self.step)
        if np.count_nonzero(finite) < finite.size:
            bad = ~finite.reshape(-1)
            if self.where is not None:
                bad = bad[self.where]
            if bad.any():
                self.fail(bad, "NaN/inf in the policy output")
                self.end(self.failed[self.slots // self.n_ep])
                if not self.slots.size:
                    return None
        actions = actions.reshape(self.flat.shape[0], *actions.shape[2:])
        return actions if self.where is None else actions[self.where]

    def step_envs(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One step of every live env (recorded, with `record`): observations, rewards, done."""
        recorder = self.recorder
        if recorder is not None:
            before = self.seen(self.flat.copy() if self.where is None else self.flat[self.where])
        obs, rewards, done = self.lockstep.step(actions)
        self.running += rewards
        learned = rewards if self.floored is None else self.floored.add(rewards)
        if recorder is not None:
            recorder.add(self.slots, before, actions, learned)
        self.step += 1
        return obs, rewards, done

    def check(self, obs: np.ndarray, rewards: np.ndarray) -> bool:
        """Fail the individuals given a non-finite observation or reward, or whose return overflowed.

        Whether any was failed; an env with bounded dynamics cannot give one.
        """
        if self.lockstep.bounded:
            return False
        failures = False
        if np.count_nonzero(np.isfinite(obs)) < obs.size:
            self.fail(~np.isfinite(obs).all(axis=1), "NaN/inf in the observation")
            failures = True
        if np.count_nonzero(np.isfinite(rewards)) < rewards.size:
            self.fail(~np.isfinite(rewards), "NaN/inf in the reward")
            failures = True
        if np.count_nonzero(np.isfinite(self.running)) < self.running.size:  # finite rewards
            self.fail(~np.isfinite(self.running), "the return overflowed")
            failures = True
        return failures

    def see(self, obs: np.ndarray) -> None:
        """Put the live slots' new observations in the actor's grid."""
        if self.where is None:
            self.flat[...] = obs
        else:  # each line moved as one opaque item: a fraction of the cost of a 2-d scatter
            self.flat_lines[self.where] = np.ascontiguousarray(obs, dtype=self.flat.dtype).view(
                self.line
            )

    def end_episodes(self, done: np.ndarray, failures: bool, obs: np.ndarray) -> None:
        """End the live slots that are done, or failed (after `failures`).

        The going slots' observations, what the policy sees next, join the sums.
        """
        finished = done | self.failed[self.slots // self.n_ep] if failures else done
        sums = self.sums
        if np.count_nonzero(finished):
            if self.recorder is not None:
                terminated = self.lockstep.terminated[finished]
                self.recorder.end(self.slots[finished], terminated, self.seen(obs[finished]))
            self.end(finished)
            if sums is not None:
                sums.add(obs[~finished])
        elif sums is not None:
            sums.add(obs)

    def episodes(self) -> Episodes:
        """The outcome, once every slot has ended."""
        n_ind, n_ep, sums = self.n_ind, self.n_ep, self.sums
        trajectories = self.recorder.trajectories(n_ind, n_ep) if self.recorder is not None else []
        obs_moments = sums.per_individual(n_ind, self.failed) if sums is not None else None
        return Episodes(
            self.returns,
            self.lengths,
            self.failed,
            self.reasons,
            trajectories,
            obs_moments,
            None if self.floored is None else self.floored.returns,
        )

    def seen(self, observations: np.ndarray) -> np.ndarray:
        """What the policies see of observations: filtered or as they are, float32."""
        if self.obs_filter is None:
            return observations.astype(np.float32, copy=False)
        return self.obs_filter(observations)

    def fail(self, bad: np.ndarray, what: str) -> None:
        """Fail the individuals of the live slots `bad` (a mask), each with its first reason."""
        n_ep = self.n_ep
        for slot in self.slots[bad]:
            row = int(slot) // n_ep
            if not self.failed[row]:
                self.failed[row] = True
                self.reasons[row] = f"{what} at step {self.step} of episode {int(slot) % n_ep}"

    def end(self, finished: np.ndarray) -> None:
        """Drop the finished live slots (a mask); their returns and lengths are final."""
        done_slots = self.slots[finished]
        self.returns.flat[done_slots] = self.running[finished]
        if self.floored is not None:
            self.floored.end(done_slots, finished)
        self.lengths.flat[done_slots] = self.step
        self.alive.flat[done_slots] = False
        if self.sums is not None:
            self.sums.end(done_slots, finished)
        unfinished = ~finished
        self.lockstep.keep(unfinished)
        self.slots, self.running = self.slots[unfinished], self.running[unfinished]
        self.lines = self.lines[unfinished]
        self.where, self.dropped = self.lines, True
