"""Fitness of a batch of candidates, on a serial or a process-pool backend.

The population is cut into chunks of consecutive individuals; a worker plays a whole chunk in
lockstep (`rollout.play`). Results do not depend on the chunking: each individual's episodes are
computed by the same operations whatever else shares its chunk. The process pool is started once
and lives for the whole session; workers build their envs once and reuse them, receive parameters
as numpy arrays, and forward their log records to the run's log through multiprocessing-logging.
"""

import logging
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

import numpy as np

from evolve import envs, lockstep
from evolve.config import Config
from evolve.envs import EnvInfo
from evolve.policy import MLPActor, MLPLayout
from evolve.rollout import Episodes, play

log = logging.getLogger("evolve.evaluation")


@dataclass(frozen=True)
class Setup:
    """What a worker needs to build its envs and policies: sent once, at pool start."""

    info: EnvInfo
    max_episode_steps: int
    hidden: tuple[int, ...]
    activation: str
    action_std: float
    vector_env: bool

    @classmethod
    def from_config(cls, cfg: Config, info: EnvInfo) -> "Setup":
        """The setup of a resolved config."""
        return cls(
            info=info,
            max_episode_steps=cfg.env.max_episode_steps,
            hidden=cfg.policy.hidden,
            activation=cfg.policy.activation,
            action_std=cfg.policy.action_std,
            vector_env=cfg.evaluation.vector_env,
        )

    def layout(self) -> MLPLayout:
        """The MLP layout for this env."""
        head = envs.action_head(self.info, self.action_std)
        return MLPLayout((self.info.obs_dim, *self.hidden, head.n_outputs), self.activation, head)


@dataclass
class Evaluation:
    """Fitness of a batch of candidates.

    Attributes:
        fitness: `(P,)` mean return over the episodes; NaN for failed candidates.
        returns: `(P, E)` per-episode returns.
        lengths: `(P, E)` real transitions per episode.
        failed: `(P,)` True where a NaN/inf stopped the candidate.
        reasons: what failed each failed candidate, by index.

    """

    fitness: np.ndarray
    returns: np.ndarray
    lengths: np.ndarray
    failed: np.ndarray
    reasons: dict[int, str]

    @property
    def env_steps(self) -> int:
        """Real transitions played."""
        return int(self.lengths.sum())


class Worker:
    """Envs and the policy layout of one process, built once and reused for every chunk."""

    def __init__(self, setup: Setup) -> None:
        self.layout = setup.layout()
        self.lockstep = lockstep.open_lockstep(
            setup.info, setup.max_episode_steps, setup.vector_env
        )

    def play(
        self, params: np.ndarray, first: int, seeds: Sequence[int], sample_key: int | None
    ) -> Episodes:
        """Play a chunk of consecutive individuals starting at population index `first`."""
        start = time.perf_counter()
        ids = np.arange(first, first + len(params))
        actor = MLPActor(self.layout, params, ids=ids, sample_key=sample_key)
        episodes = play(actor, self.lockstep, seeds)
        log.debug(
            "pid %d: individuals %d-%d, %d steps in %.3f s",
            os.getpid(),
            first,
            first + len(params) - 1,
            episodes.lengths.sum(),
            time.perf_counter() - start,
        )
        return episodes


_worker: Worker | None = None


def _watch_parent(parent: int) -> None:
    """Exit when the parent process is gone, so that no worker outlives its run."""
    while os.getppid() == parent:
        time.sleep(0.2)
    os._exit(1)


def _init_worker(setup: Setup) -> None:
    global _worker
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the main process decides how to stop
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()
    _worker = Worker(setup)


def _play_chunk(
    params: np.ndarray, first: int, seeds: list[int], sample_key: int | None
) -> Episodes:
    assert _worker is not None
    return _worker.play(params, first, seeds, sample_key)


def chunk_bounds(n: int, chunks: int) -> list[tuple[int, int]]:
    """Split range(n) into at most `chunks` consecutive, near-equal pieces.

    >>> chunk_bounds(10, 3)
    [(0, 3), (3, 7), (7, 10)]
    """
    chunks = max(1, min(chunks, n))
    edges = [round(i * n / chunks) for i in range(chunks + 1)]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def _combine(parts: list[Episodes]) -> Evaluation:
    returns = np.concatenate([p.returns for p in parts])
    failed = np.concatenate([p.failed for p in parts])
    reasons: dict[int, str] = {}
    offset = 0
    for part in parts:
        reasons.update({offset + k: v for k, v in part.reasons.items()})
        offset += len(part.failed)
    fitness = np.where(failed, np.nan, returns.mean(axis=1))
    lengths = np.concatenate([p.lengths for p in parts])
    return Evaluation(fitness, returns, lengths, failed, reasons)


class Evaluator:
    """Evaluates candidates on the configured backend; use as a context manager."""

    def __init__(self, setup: Setup, backend: str, workers: int, chunks_per_worker: int) -> None:
        self.setup = setup
        self.backend = backend
        self.workers = workers
        self.chunks = workers * chunks_per_worker if backend == "process" else 1
        self.layout = setup.layout()
        self._local: Worker | None = None
        self._pool: ProcessPoolExecutor | None = None
        if backend == "process":
            context = multiprocessing.get_context("fork")
            self._pool = ProcessPoolExecutor(
                max_workers=workers, mp_context=context, initializer=_init_worker, initargs=(setup,)
            )
        else:
            self._local = Worker(setup)

    def evaluate(
        self, params: np.ndarray, seeds: Sequence[int], sample_key: int | None = None
    ) -> Evaluation:
        """Fitness of each row of `params` over the episodes of `seeds`."""
        params = np.ascontiguousarray(params, dtype=np.float32)
        bounds = chunk_bounds(len(params), self.chunks)
        if self._local is not None:
            parts = [self._local.play(params[a:b], a, seeds, sample_key) for a, b in bounds]
            return _combine(parts)
        assert self._pool is not None
        futures: list[Future[Episodes]] = [
            self._pool.submit(_play_chunk, params[a:b], a, list(seeds), sample_key)
            for a, b in bounds
        ]
        try:
            return _combine([f.result() for f in futures])
        except BrokenProcessPool as exc:
            raise RuntimeError("a worker process died during evaluation") from exc
        finally:
            for f in futures:
                f.cancel()

    def kill(self) -> None:
        """Kill the workers at once (a second Ctrl-C)."""
        if self._pool is not None:
            for process in list(getattr(self._pool, "_processes", {}).values()):
                process.kill()

    def close(self) -> None:
        """Stop the workers."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> "Evaluator":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
