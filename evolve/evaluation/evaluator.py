"""Fitness of a batch of candidates, on a serial, process-pool or Ray backend.

The population is cut into chunks of consecutive individuals (`chunks.chunk_bounds`); a worker
plays a whole chunk in lockstep (`rollout.play`). Results do not depend on the chunking: each
individual's episodes are computed by the same operations whatever else shares its chunk. The pool
is started once and lives for the whole session; workers build their envs once (`Setup`) and reuse
them, receive candidates as arrays, and forward their log records to the run's log. What changes
from one evaluation to the next besides the candidates and seeds (sampling, recording, the
observation filter) travels with every chunk as `PlayOptions`: the one channel of per-generation
state from the session to the workers. A chunk whose worker dies or hangs is retried.
"""

import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol, TypeVar

import numpy as np

from evolve.envs import import_env_module, lockstep
from evolve.errors import RunFailure, UsageError, install_hint
from evolve.evaluation.chunks import chunk_bounds
from evolve.evaluation.pool import WorkerPool
from evolve.evaluation.rollout import Episodes, Seeds, Trajectory, play
from evolve.evaluation.scheduler import TaskLost
from evolve.evaluation.setup import Setup
from evolve.policies.base import Batch
from evolve.policies.normalization import Moments, ObsFilter

log = logging.getLogger("evolve.evaluation")
T = TypeVar("T")  # what a task returns

Progress = Callable[[int, int, int], None]
"""Told, as an evaluation's chunks finish: chunks done, chunks in all, env steps so far."""


@dataclass(frozen=True)
class PlayOptions:
    """How the candidates of one evaluation play, sent with every chunk.

    Attributes:
        sample_key: key of the counter-based noise for sampled actions (None: greedy actions).
        record: keep the episodes' observations, actions and rewards (policy gradients).
        obs_filter: what the policies see of each observation (None: the observation itself).
        obs_stats: add up the raw observations each individual saw (for normalisation).
        reward_floor: training only: each reward the algorithm learns from is at least this.
    """

    sample_key: int | None = None
    record: bool = False
    obs_filter: ObsFilter | None = None
    obs_stats: bool = False
    reward_floor: float | None = None


@dataclass
class Evaluation:
    """Fitness of a batch of candidates.

    Attributes:
        fitness: `(P,)` mean return over the episodes; NaN for failed candidates.
        returns: `(P, E)` per-episode returns.
        lengths: `(P, E)` real transitions per episode.
        failed: `(P,)` True where a NaN/inf stopped the candidate (or its return overflowed).
        reasons: what failed each failed candidate, by index.
        trajectories: the recorded episodes, when asked for (candidate-major).
        sample_key: the key of the noise that sampled the actions (None: greedy).
        obs_moments: the moments of the observations each candidate saw, when asked for.
        learned: `(P,)` with a reward floor, the mean return of the floored rewards, what the
            algorithm learns from (NaN for failed candidates); None without one.
    """

    fitness: np.ndarray
    returns: np.ndarray
    lengths: np.ndarray
    failed: np.ndarray
    reasons: dict[int, str]
    trajectories: list[Trajectory] = field(default_factory=list)
    sample_key: int | None = None
    obs_moments: Moments | None = None
    learned: np.ndarray | None = None

    @property
    def env_steps(self) -> int:
        """Real transitions played."""
        return int(self.lengths.sum())

    def rows(self, start: int, stop: int) -> "Evaluation":
        """The evaluation of candidates `start` to `stop - 1`, renumbered from 0."""
        rows, moments = slice(start, stop), self.obs_moments
        return Evaluation(
            self.fitness[rows],
            self.returns[rows],
            self.lengths[rows],
            self.failed[rows],
            {k - start: v for k, v in self.reasons.items() if start <= k < stop},
            [
                replace(t, individual=t.individual - start)
                for t in self.trajectories
                if start <= t.individual < stop
            ],
            self.sample_key,
            None if moments is None else moments[rows],
            None if self.learned is None else self.learned[rows],
        )


class Worker:
    """Envs and the representation of one process, built once and reused for every chunk."""

    def __init__(self, setup: Setup) -> None:
        self.setup = setup
        self.lockstep = lockstep.open_lockstep(
            setup.info, setup.max_episode_steps, setup.vector_env
        )

    def play(self, batch: Batch, first: int, seeds: Seeds, options: PlayOptions) -> Episodes:
        """Play a chunk of consecutive candidates starting at population index `first`."""
        start = time.perf_counter()
        ids = np.arange(first, first + len(batch))
        actor = self.setup.representation.actor(batch, ids=ids, sample_key=options.sample_key)
        episodes = play(
            actor,
            self.lockstep,
            seeds,
            options.record,
            options.obs_filter,
            options.obs_stats,
            options.reward_floor,
        )
        log.debug(
            "pid %d: individuals %d-%d, %d steps in %.3f s",
            os.getpid(),
            first,
            first + len(batch) - 1,
            episodes.lengths.sum(),
            time.perf_counter() - start,
        )
        return episodes


_worker: Worker | None = None


def _init_worker(setup: Setup) -> None:
    global _worker
    import_env_module(setup.info.id)  # a Ray worker is not forked from the main process
    _worker = Worker(setup)


def _play_chunk(batch: Batch, first: int, seeds: Seeds, options: PlayOptions) -> Episodes:
    if _worker is None:
        raise RuntimeError("a chunk reached a process whose worker was never initialised")
    return _worker.play(batch, first, seeds, options)


def _combine(parts: list[Episodes], sample_key: int | None) -> Evaluation:
    returns = np.concatenate([p.returns for p in parts])
    failed = np.concatenate([p.failed for p in parts])
    reasons: dict[int, str] = {}
    trajectories: list[Trajectory] = []
    offset = 0
    for part in parts:
        reasons.update({offset + k: v for k, v in part.reasons.items()})
        trajectories += [replace(t, individual=offset + t.individual) for t in part.trajectories]
        offset += len(part.failed)
    with np.errstate(over="ignore", invalid="ignore"):
        fitness = returns.mean(axis=1)
    overflowed = ~failed & ~np.isfinite(fitness)  # finite rewards whose sum is not
    for index in np.flatnonzero(overflowed):
        reasons[int(index)] = "the return overflowed to a non-finite value"
    failed = failed | overflowed
    fitness = np.where(failed, np.nan, fitness)
    lengths = np.concatenate([p.lengths for p in parts])
    found = [p.obs_moments for p in parts]
    moments = None
    if found and all(m is not None for m in found):
        moments = Moments(
            *(np.concatenate([getattr(m, k) for m in found]) for k in ("count", "mean", "m2"))
        )
    learned = None
    if parts and all(p.learned_returns is not None for p in parts):
        with np.errstate(over="ignore", invalid="ignore"):
            floored = np.concatenate([p.learned_returns for p in parts]).mean(axis=1)
        learned = np.where(failed, np.nan, floored)
    return Evaluation(
        fitness, returns, lengths, failed, reasons, trajectories, sample_key, moments, learned
    )


class Pool(Protocol):
    """What the evaluator needs of a pool of workers (`pool.WorkerPool`, `ray_backend.RayPool`)."""

    def map(
        self,
        fn: Callable[..., T],
        tasks: Sequence[tuple[Any, ...]],
        deadline: float,
        on_result: Callable[[int, T], None] | None = None,
    ) -> list[T]:
        """`[fn(*args) for args in tasks]` on the workers, in task order; `TaskLost` on lost ones.

        `on_result(index, result)` is called as each task's result arrives.
        """
        ...

    def kill(self) -> None:
        """Stop every worker at once."""
        ...

    def close(self) -> None:
        """Stop the workers cleanly."""
        ...


class Evaluator:
    """Evaluates candidates on the configured backend; use as a context manager.

    Args:
        setup: what the workers build.
        backend: "serial" (in this process), "process" (a `WorkerPool`) or "ray".
        workers: worker processes.
        chunks_per_worker: chunks per worker and evaluation, in rounds of shrinking chunks (load
            balance; see `chunk_bounds`).
        chunk_timeout: seconds a chunk may take before its worker is killed and the chunk retried;
            0 derives a generous one from the chunk's size and the episode limit.
        retries: how many times a chunk whose worker died or hung is given again.
        ray_address: with backend "ray", the cluster to join ("" starts a private local Ray).
    """

    def __init__(
        self,
        setup: Setup,
        backend: str,
        workers: int,
        chunks_per_worker: int,
        chunk_timeout: float = 0.0,
        retries: int = 2,
        ray_address: str = "",
    ) -> None:
        self.setup = setup
        self.backend = backend
        self.workers = workers if backend != "serial" else 1
        self.rounds = chunks_per_worker if backend != "serial" else 1
        self.chunk_timeout = chunk_timeout
        self._local: Worker | None = None
        self._pool: Pool | None = None
        if backend == "process":
            self._pool = WorkerPool(workers, _init_worker, (setup,), retries=retries)
        elif backend == "ray":
            try:
                from evolve.evaluation.ray_backend import RayPool
            except ImportError as exc:
                raise UsageError(f"--backend ray needs Ray: {install_hint('ray')} ({exc})") from exc
            ray_pool = RayPool(
                workers, _init_worker, (setup,), retries=retries, address=ray_address
            )
            self.workers = ray_pool.workers  # on a cluster: one actor per CPU
            self._pool = ray_pool
        else:
            self._local = Worker(setup)

    def deadline(self, individuals: int, episodes: int) -> float:
        """Seconds a chunk may take: the configured timeout, or 60 s + 1 ms per possible env step."""
        if self.chunk_timeout > 0:
            return self.chunk_timeout
        return 60.0 + 1e-3 * individuals * episodes * self.setup.max_episode_steps

    def evaluate(
        self,
        candidates: object,
        seeds: Seeds,
        options: PlayOptions | None = None,
        label: str = "evaluation",
        progress: Progress | None = None,
    ) -> Evaluation:
        """Fitness of each candidate over the episodes of `seeds`.

        Args:
            candidates: a batch of the representation, or what its `batch` accepts.
            seeds: one env reset seed per episode, shared by every candidate; or a `(P, E)`
                array, each candidate's own.
            options: how they play (default: greedy, nothing recorded, no filter).
            label: names the occasion in a failure's message.
            progress: called as chunks finish, with chunks done, chunks in all and env steps.

        Raises:
            RunFailure: a chunk kept killing or hanging its worker.
        """
        options = options or PlayOptions()
        batch: Batch = self.setup.representation.batch(candidates)
        bounds = chunk_bounds(len(batch), self.workers, self.rounds)
        counted = [0, 0]  # chunks done, env steps

        def arrived(_: int, episodes: Episodes) -> None:
            counted[0] += 1
            counted[1] += int(episodes.lengths.sum())
            if progress is not None:
                progress(counted[0], len(bounds), counted[1])

        own = isinstance(seeds, np.ndarray) and seeds.ndim == 2
        if own and len(seeds) != len(batch):
            raise ValueError(f"{len(seeds)} rows of seeds for {len(batch)} candidates")

        def chunk_seeds(a: int, b: int) -> Seeds:
            return seeds[a:b] if isinstance(seeds, np.ndarray) and own else list(seeds)

        if self._local is not None:
            parts = []
            for a, b in bounds:
                parts.append(self._local.play(batch[a:b], a, chunk_seeds(a, b), options))
                arrived(len(parts), parts[-1])
            return _combine(parts, options.sample_key)
        if self._pool is None:
            raise RuntimeError("the evaluator is closed")
        tasks = [(batch[a:b], a, chunk_seeds(a, b), options) for a, b in bounds]
        episodes = int(np.shape(seeds)[-1])
        deadline = self.deadline(max(b - a for a, b in bounds), episodes)
        try:
            parts = self._pool.map(_play_chunk, tasks, deadline, arrived)
            return _combine(parts, options.sample_key)
        except TaskLost as lost:
            a, b = bounds[lost.index]
            raise RunFailure(
                f"{label}: individuals {a}-{b - 1} failed {lost.attempts} times on "
                f"{self.setup.info.id}: {lost.reason}"
            ) from lost

    def kill(self) -> None:
        """Kill the workers at once (a second Ctrl-C)."""
        if self._pool is not None:
            self._pool.kill()

    def close(self) -> None:
        """Stop the workers."""
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def __enter__(self) -> "Evaluator":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
