"""The loop every algorithm runs: ask -> evaluate -> tell -> record -> report.

The session owns the bookkeeping once for all algorithms: the generation counter, the champion
(best valid training fitness so far), cumulative env steps, evaluations and seconds, the held-out
evaluation that decides `--target`, the history row, the champion file and the reporters.
"""

import logging
import math
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evolve import __version__, config, logs, rundir, seeding, store
from evolve.algorithms import ALGORITHMS
from evolve.algorithms.base import ranking
from evolve.config import Config
from evolve.envs import EnvInfo
from evolve.errors import EnvFault
from evolve.evaluation import Evaluator, Setup
from evolve.history import HistoryWriter, Row, statistics

log = logging.getLogger("evolve.session")


class Terminated(BaseException):
    """Raised in the main thread when SIGTERM arrives."""


class Reporter:
    """Receives session events; every method is a no-op by default."""

    def end_generation(self, row: Row) -> None:
        """Called once a generation's row is recorded."""

    def found_solution(self, row: Row) -> None:
        """Called when the champion's held-out return reaches the target."""


@dataclass
class Outcome:
    """How a session ended."""

    generations: int
    env_steps: int
    seconds: float
    champion_fitness: float
    eval_return: float | None
    solved: bool
    reason: str


class Session:
    """Runs one configured algorithm on one env, writing into a run directory."""

    def __init__(
        self,
        config: Config,
        run_dir: Path,
        evaluator: Evaluator,
        reporters: tuple[Reporter, ...] = (),
    ) -> None:
        if config.run.target is None:
            raise ValueError("resolve the config (config.resolve) before running it")
        self.target: float = config.run.target
        self.config = config
        self.run_dir = run_dir
        self.evaluator = evaluator
        self.reporters = reporters
        cls = ALGORITHMS[config.run.algorithm]
        n_params = evaluator.layout.n_params
        self.algorithm = cls(
            config.algorithm, n_params, seeding.algorithm_generator(config.run.seed)
        )
        self.champion: np.ndarray | None = None
        self.champion_fitness = -math.inf
        self.champion_evaluated = False

    def heldout_return(self, generation: int) -> float:
        """Mean greedy return of the champion on fresh episodes that never serve training."""
        assert self.champion is not None
        run = self.config.run
        seeds = seeding.heldout_episode_seeds(run.seed, generation, run.eval_episodes)
        return float(self.evaluator.evaluate(self.champion[None], seeds).fitness[0])

    def _update_champion(self, candidates: np.ndarray, fitness: np.ndarray) -> bool:
        best = int(ranking(fitness)[0])
        if np.isnan(fitness[best]) or fitness[best] < self.champion_fitness:
            return False
        self.champion = candidates[best].copy()
        self.champion_fitness = float(fitness[best])
        self.champion_evaluated = False
        return True

    def run(self) -> Outcome:
        """Run generations until the target, the step budget or the generation limit."""
        run, env_id = self.config.run, self.config.env.id
        episodes = self.config.evaluation.episodes
        stochastic = self.config.policy.stochastic
        history = HistoryWriter(self.run_dir / "history.csv")
        start = time.perf_counter()
        env_steps = evaluations = 0
        eval_return: float | None = None
        try:
            for generation in range(run.generations):
                candidates = self.algorithm.ask()
                seeds = seeding.training_episode_seeds(run.seed, generation, episodes)
                key = seeding.sampling_key(run.seed, generation) if stochastic else None
                result = self.evaluator.evaluate(candidates, seeds, key)
                for index, reason in sorted(result.reasons.items()):
                    log.warning(
                        "generation %d: individual %d failed on %s: %s",
                        generation,
                        index,
                        env_id,
                        reason,
                    )
                self.algorithm.tell(result.fitness)
                env_steps += result.env_steps
                evaluations += len(candidates)
                changed = self._update_champion(candidates, result.fitness)
                last = generation + 1 >= run.generations or 0 < run.max_env_steps <= env_steps
                reached = self.champion_fitness >= self.target and not self.champion_evaluated
                periodic = run.eval_every > 0 and (generation + 1) % run.eval_every == 0
                eval_now = self.champion is not None and (reached or periodic or last)
                eval_return = self.heldout_return(generation) if eval_now else None
                if eval_now:
                    self.champion_evaluated = True
                if changed or eval_now:
                    self._save_champion(generation, eval_return)
                row = Row(
                    generation=generation,
                    env_steps=env_steps,
                    evaluations=evaluations,
                    seconds=round(time.perf_counter() - start, 3),
                    failed=int(result.failed.sum()),
                    eval_return=eval_return,
                    **statistics(result.fitness),
                )
                history.append(row)
                for reporter in self.reporters:
                    reporter.end_generation(row)
                solved = eval_return is not None and eval_return >= self.target
                if solved:
                    for reporter in self.reporters:
                        reporter.found_solution(row)
                if solved or last:
                    reason = (
                        "solved"
                        if solved
                        else (
                            "generation limit"
                            if generation + 1 >= run.generations
                            else "env-step budget"
                        )
                    )
                    log.info("stopped after generation %d: %s", generation, reason)
                    return Outcome(
                        generation + 1,
                        env_steps,
                        row.seconds,
                        self.champion_fitness,
                        eval_return,
                        solved,
                        reason,
                    )
            raise AssertionError("unreachable: the last generation always stops the loop")
        finally:
            history.close()

    def _save_champion(self, generation: int, eval_return: float | None) -> None:
        assert self.champion is not None
        meta = {
            "generation": generation,
            "fitness": self.champion_fitness,
            "eval_return": eval_return,
            "env": self.config.env.id,
            "algorithm": self.config.run.algorithm,
        }
        store.save_champion(self.run_dir, self.champion, meta)


def execute(
    cfg: Config, info: EnvInfo, run_dir: Path, reporters: tuple[Reporter, ...] = ()
) -> Outcome:
    """Run a resolved config in a new run directory: config.toml, the log, the pool, the session."""
    store.atomic_write(run_dir / rundir.CONFIG_FILE, config.dumps(cfg).encode())
    with logs.run_log(run_dir) as logger:
        logger.info(
            "evolve %s: run %s of %s with %s",
            __version__,
            run_dir.name,
            cfg.env.id,
            cfg.run.algorithm,
        )
        setup = Setup.from_config(cfg, info)
        ev = cfg.evaluation
        try:
            with Evaluator(setup, ev.backend, ev.workers, ev.chunks_per_worker) as evaluator:
                return Session(cfg, run_dir, evaluator, reporters).run()
        except EnvFault as fault:
            logger.error("%s\n%s", fault, fault.traceback_text)
            raise
        except (KeyboardInterrupt, Terminated):
            logger.info("interrupted: workers stopped")
            raise
        except Exception:
            logger.error("unexpected failure\n%s", traceback.format_exc())
            raise
