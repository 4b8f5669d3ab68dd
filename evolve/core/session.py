"""The loop every algorithm runs: ask -> evaluate -> tell -> record -> checkpoint -> report.

The session owns the bookkeeping once for all algorithms: the generation counter, the champion,
cumulative env steps, evaluations and seconds, the observation statistics of a normalising run,
the held-out evaluation that decides `--target`, the history row and the algorithm's record
files, the champion file, checkpoints and the reporters.

The champion is the best contender by training fitness so far (a tie goes to the newer), where
the contenders are the asked candidates, or the algorithm's `center()` when it has one (the
distribution mean of an evolution strategy, evaluated beside the candidates: on their episodes,
or on its own start, `evolve.core.starts`; its episodes counted in the env steps unless
`evaluation.count_center = false`); the latest generation's best contender with
`run.champion = "latest"`, and for an algorithm whose one candidate is its current policy
(`Needs.current_policy`).
It is saved with the observation filter it was evaluated with.
"""

import copy
import json
import logging
import math
import time
from collections.abc import Iterator, Sequence
from contextlib import AbstractContextManager, contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from evolve.config import Config
from evolve.core import (
    checkpoint,
    history,
    machine,
    pinned,
    rundir,
    seeding,
    selected,
    starts,
    store,
)
from evolve.core.algorithm import Algorithm, Recorded
from evolve.core.champion import playable
from evolve.core.checkpoint import SessionState
from evolve.core.history import CsvAppender, HistoryWriter, Row, statistics
from evolve.core.shaping import ranking
from evolve.core.signals import GenerationAbandoned, GracefulStop
from evolve.core.stop import Stop
from evolve.errors import RunFailure, UsageError
from evolve.evaluation import Evaluation, Evaluator, PlayOptions
from evolve.evaluation.rollout import Seeds
from evolve.policies.normalization import ObsFilter, ObsStats

log = logging.getLogger("evolve.session")


@dataclass
class Outcome:
    """How a session ended.

    Attributes:
        generations: generations done in all (the next one to run).
        env_steps: training env steps in all.
        seconds: wall-clock seconds in all, resumes included.
        eval_seconds: of `seconds`, those the held-out evaluations took.
        champion_fitness: the champion's training fitness.
        eval_return: the held-out return of the last generation (None: not measured); of the
            champion, for a resumed run that had no generation left to run.
        reason: why it stopped (`Stop`).
    """

    generations: int
    env_steps: int
    seconds: float
    eval_seconds: float
    champion_fitness: float
    eval_return: float | None
    reason: Stop

    @property
    def solved(self) -> bool:
        """Whether the held-out return reached the target."""
        return self.reason is Stop.SOLVED


@dataclass
class Snapshot:
    """A generation's checkpoint in memory: taken at its start, restored if a signal drops it.

    Copies of the session's progress and of the algorithm's state (as a checkpoint holds it),
    since the generation goes on to change both.
    """

    progress: SessionState
    arrays: dict[str, np.ndarray]
    meta: dict[str, Any]

    @classmethod
    def take(cls, progress: SessionState, algorithm: "Algorithm[Any]") -> "Snapshot":
        """The snapshot of now."""
        arrays, meta = algorithm.state()
        return cls(
            copy.deepcopy(progress),
            {k: np.array(v, copy=True) for k, v in arrays.items()},
            json.loads(json.dumps(meta)),
        )


def generation_inputs(
    config: Config, algorithm: "Algorithm[Any]", generation: int, obs_filter: ObsFilter | None
) -> tuple[Any, int, Seeds, PlayOptions]:
    """What a generation evaluates, and how.

    Returns the asked candidates, then the center if the algorithm has one (as one batch); how
    many were asked; the episode seeds (`starts.training_seeds`: shared, or a row each); and how
    they play (`obs_filter`: the statistics of the generations before; None without
    normalisation).
    """
    rep = algorithm.representation
    batch = rep.batch(algorithm.ask())
    asked = len(batch)
    center = algorithm.center()
    if center is not None:
        batch = rep.concat(batch, rep.batch(center))
    seed = config.run.seed
    seeds = starts.training_seeds(config, type(algorithm), generation, asked, center is not None)
    sampled = algorithm.needs.sampled_actions or config.policy.stochastic
    options = PlayOptions(
        sample_key=seeding.sampling_key(seed, generation) if sampled else None,
        record=algorithm.needs.trajectories,
        obs_filter=obs_filter,
        obs_stats=obs_filter is not None,
        reward_floor=config.evaluation.reward_floor,
    )
    return batch, asked, seeds, options


class Reporter:
    """Receives the session's events; every method is a no-op by default.

    The stock ones, and a function of the row as one, are in `evolve.core.reporters`.
    """

    def start_run(self, session: "Session") -> None:
        """Called once the session is ready, before its first generation (also on resume)."""

    def start_generation(self, generation: int) -> None:
        """Called before a generation is asked for candidates."""

    def evaluation_progress(self, generation: int, done: int, chunks: int, env_steps: int) -> None:
        """Called as the chunks of a generation's evaluation finish (`done` of `chunks`)."""

    def post_evaluate(self, generation: int, values: np.ndarray) -> None:
        """Called once a generation is evaluated, with the values its row's statistics are of.

        The candidates' training fitness (NaN for a failed one); REINFORCE's episode returns.
        """

    def end_generation(self, row: Row) -> bool | None:
        """Called once a generation's row is recorded; return False to stop the run."""
        return None

    def found_solution(self, row: Row) -> None:
        """Called when the champion's held-out return reaches the target."""

    def end_run(self, outcome: Outcome) -> None:
        """Called once the run has stopped, for whatever reason, its last checkpoint written."""


class Session:
    """Runs one configured algorithm on one env, writing into a run directory."""

    def __init__(
        self,
        config: Config,
        run_dir: Path,
        evaluator: Evaluator,
        reporters: Sequence[Reporter] = (),
        stop: GracefulStop | None = None,
    ) -> None:
        if config.run.target is None:
            raise ValueError("resolve the config (config.resolve) before running it")
        self.target: float = config.run.target
        self.config = config
        self.run_dir = run_dir
        self.evaluator = evaluator
        self.representation = evaluator.setup.representation
        self.obs_dim = evaluator.setup.info.obs_dim
        #: the observation length of the statistics and the champion's filter; None: no filter
        self.filter_dim = self.obs_dim if config.policy.normalize_obs else None
        self.reporters = tuple(reporters)
        self.recorded = Recorded()  # the algorithm's extra records of the last generation
        self.stop = stop
        self.algorithm = selected.new_algorithm(config, self.representation)
        self.progress = SessionState(
            obs_stats=ObsStats.empty(self.obs_dim) if config.policy.normalize_obs else None
        )
        self.pinned = pinned.record(config)  # what the results depend on, in every checkpoint
        self.verdicts = checkpoint.Verdicts()  # of the run's checkpoint files
        self.newest_checkpoint: Path | None = None  # written or resumed from by this session

    def resume(self) -> None:
        """Continue from the newest intact checkpoint (the records beyond it are dropped).

        A run with no checkpoint yet (stopped before its first) starts from generation 0, as
        `run` would have.
        """
        restored = checkpoint.restore_latest(
            self.run_dir, self.algorithm, self.pinned, self.filter_dim, self.verdicts
        )
        if restored is None:
            log.warning(
                "run %s has no checkpoint yet: starting from generation 0", self.run_dir.name
            )
        else:
            self.progress = restored
            self._warn_if_made_elsewhere(restored.made_on)
            self.newest_checkpoint = checkpoint.path_for(self.run_dir, restored.generation)
        done, limit = self.progress.generation, self.config.run.generations
        if limit < done:
            raise UsageError(
                f"--generations {limit}: run {self.run_dir.name} has already done {done} "
                "generations (resume continues to a later one)"
            )
        if self.progress.finished is Stop.GENERATION_LIMIT:
            self.progress.finished = None  # the limit may have been raised: the loop re-checks it
        generation = self.progress.generation
        history.truncate(self.run_dir / rundir.HISTORY_FILE, generation, expect_rows=generation)
        for name in self.algorithm.records.files:
            history.truncate(self.run_dir / name, generation)
        if self.progress.champion is not None:
            self._save_champion()
        log.info("resumed into generation %d", self.progress.generation)

    def _warn_if_made_elsewhere(self, made_on: dict[str, str] | None) -> None:
        """One warning when the checkpoint was made on a machine whose results may differ."""
        if made_on is None:  # written before checkpoints recorded it
            return
        keys = machine.keys_for(self.evaluator.setup.info.entry_point)
        changes = machine.differences(made_on, keys=keys)
        if changes:
            log.warning(
                "run %s was made on another machine (%s): its continuation here will not be "
                "bit-identical to one there",
                self.run_dir.name,
                "; ".join(changes),
            )

    def obs_filter(self) -> ObsFilter | None:
        """What the policies of the next evaluation see of an observation (None: all of it)."""
        stats = self.progress.obs_stats
        return None if stats is None else stats.filter(self.config.policy.obs_clip)

    def heldout_return(self, generation: int) -> float:
        """Mean greedy return of the champion on fresh episodes that never serve training."""
        champion = self.progress.champion
        if champion is None:
            raise RuntimeError("no champion to evaluate yet")
        run = self.config.run
        seeds = seeding.heldout_episode_seeds(run.seed, generation, run.eval_episodes)
        size = run.eval_block or len(seeds)
        one, obs_filter = playable(champion, self.representation, self.filter_dim)
        batch = one
        for _ in range(len(seeds) // size - 1):
            batch = self.representation.concat(batch, one)
        label = f"generation {generation} held-out evaluation"
        options = PlayOptions(obs_filter=obs_filter)
        blocks = np.array(seeds, dtype=np.int64).reshape(-1, size)
        with self._abandonable():
            result = self.evaluator.evaluate(batch, blocks, options, label)
        with np.errstate(over="ignore", invalid="ignore"):
            mean = math.nan if result.failed.any() else float(result.returns.ravel().mean())
        if not math.isfinite(mean):  # NaN/inf met, or finite returns whose sum is not
            why = next(iter(result.reasons.values()), "the mean return overflowed")
            log.warning("%s of the champion failed on %s: %s", label, self.config.env.id, why)
            return math.nan
        return mean

    def _update_champion(
        self,
        generation: int,
        batch: Any,
        offset: int,
        fitness: np.ndarray,
        obs_filter: ObsFilter | None,
    ) -> int | None:
        """Make the best contender (rows `offset` on of the batch) the champion, if it deserves.

        `obs_filter` is the filter the batch was evaluated with, saved with the champion so that
        it plays as it was selected (not the statistics its own generation has since added).
        Returns the new champion's row of the batch (None: the champion stays).
        """
        contenders = fitness[offset:]
        best = int(ranking(contenders)[0])
        p = self.progress
        keeps_best = self.config.run.champion == "best" and not self.algorithm.needs.current_policy
        if np.isnan(contenders[best]) or (contenders[best] < p.champion_fitness and keeps_best):
            return None
        p.champion = self.representation.champion_arrays(batch, offset + best)
        if obs_filter is not None:
            p.champion |= obs_filter.to_arrays()
        p.champion_fitness = float(contenders[best])
        p.champion_generation, p.champion_evaluated, p.champion_eval_return = (
            generation,
            False,
            None,
        )
        return offset + best

    def _evaluate(
        self, generation: int, obs_filter: ObsFilter | None
    ) -> tuple[Any, int, Evaluation]:
        """Ask, and evaluate the candidates (and the center) on the generation's episodes.

        Returns:
            batch: the candidates, then the center if the algorithm has one.
            asked: how many of them the algorithm asked for.
            evaluation: their evaluation.
        """
        batch, asked, seeds, options = generation_inputs(
            self.config, self.algorithm, generation, obs_filter
        )
        reporters = self.reporters

        def progress(done: int, chunks: int, env_steps: int) -> None:
            for reporter in reporters:
                reporter.evaluation_progress(generation, done, chunks, env_steps)

        label = f"generation {generation}"
        with self._abandonable():
            result = self.evaluator.evaluate(batch, seeds, options, label, progress)
        for index, reason in sorted(result.reasons.items()):
            who = f"individual {index}" if index < asked else "the center"
            log.warning(
                "generation %d: %s failed on %s: %s", generation, who, self.config.env.id, reason
            )
        return batch, asked, result

    def _generation(
        self, generation: int, started: float, seconds_before: float
    ) -> tuple[Row, Recorded]:
        """Evaluate one generation, update the algorithm and the champion.

        Returns its history row, and the algorithm's extra records of it.
        """
        run, p, algo = self.config.run, self.progress, self.algorithm
        obs_filter = self.obs_filter()  # of the generations before: this one plays with it
        batch, asked, result = self._evaluate(generation, obs_filter)
        training = result if asked == len(batch) else result.rows(0, asked)
        shift = self.config.evaluation.reward_shift
        learned = training.fitness if training.learned is None else training.learned
        if shift:
            learned = learned - shift * training.lengths.mean(axis=1)
        algo.tell(learned, training)
        if p.obs_stats is not None and training.obs_moments is not None:
            p.obs_stats.add(training.obs_moments)
        counted = result if self.config.evaluation.count_center else training
        steps_before, p.env_steps = p.env_steps, p.env_steps + counted.env_steps
        p.evaluations += len(counted.fitness)
        new_champion = self._update_champion(
            generation, batch, 0 if asked == len(batch) else asked, result.fitness, obs_filter
        )
        changed = new_champion is not None
        # an asked candidate (not the center) that became champion: the algorithm may describe it
        recorded = algo.record(new_champion if asked == len(batch) else None)
        reached = p.champion_fitness >= self.target and not p.champion_evaluated
        periodic = (run.eval_every > 0 and (generation + 1) % run.eval_every == 0) or (
            run.eval_every_steps > 0
            and steps_before // run.eval_every_steps < p.env_steps // run.eval_every_steps
        )
        eval_now = p.champion is not None and (reached or periodic)
        eval_return = None
        if eval_now:
            clock = time.perf_counter()
            eval_return = self.heldout_return(generation)
            p.eval_seconds = round(p.eval_seconds + time.perf_counter() - clock, 3)
        if eval_now:
            p.champion_evaluated, p.champion_eval_return = True, eval_return
        if changed or eval_now:
            self._save_champion()
        p.generation = generation + 1
        p.seconds = round(seconds_before + time.perf_counter() - started, 3)
        if eval_return is not None and eval_return >= self.target:
            p.finished = Stop.SOLVED
        elif generation + 1 >= run.generations:
            p.finished = Stop.GENERATION_LIMIT
        elif 0 < run.max_env_steps <= p.env_steps:
            p.finished = Stop.STEP_BUDGET
        summarised = training.returns.ravel() if algo.needs.current_policy else training.fitness
        for reporter in self.reporters:
            reporter.post_evaluate(generation, summarised)
        row = Row(
            generation=generation,
            env_steps=p.env_steps,
            evaluations=p.evaluations,
            seconds=p.seconds,
            failed=int(training.failed.sum()),
            eval_return=eval_return,
            **statistics(summarised),
        )
        return row, recorded

    def run(self) -> Outcome:
        """Run generations until the target, the budget, the limit, a signal or a reporter stops it."""
        run, p = self.config.run, self.progress
        own = self.algorithm.records
        history_out = HistoryWriter(self.run_dir / rundir.HISTORY_FILE, own.columns)
        records = {
            name: CsvAppender(self.run_dir / name, header) for name, header in own.files.items()
        }
        writers: list[CsvAppender] = [history_out, *records.values()]
        started, seconds_before = time.perf_counter(), p.seconds
        eval_return = p.champion_eval_return  # a resumed run that is already over keeps its own
        reason: Stop | None = None
        try:
            if p.generation == 0 and not checkpoint.saved(self.run_dir):
                self._checkpoint(writers)
            for reporter in self.reporters:
                reporter.start_run(self)
            while reason is None and p.finished is None and p.generation < run.generations:
                for reporter in self.reporters:
                    reporter.start_generation(p.generation)
                before = Snapshot.take(p, self.algorithm)  # the checkpoint of this generation
                try:
                    row, recorded = self._generation(p.generation, started, seconds_before)
                except GenerationAbandoned:
                    p = self.progress = before.progress
                    self.algorithm.restore(before.arrays, before.meta)
                    reason = Stop.INTERRUPTED
                    self._checkpoint(writers)
                    log.info("%s during generation %d: it is dropped", reason, p.generation)
                    break
                self._write_records(row, recorded, history_out, records)
                self.recorded = recorded
                eval_return = row.eval_return
                verdicts = [reporter.end_generation(row) for reporter in self.reporters]
                if self.stop is not None and self.stop.requested and not p.finished:
                    reason = Stop.INTERRUPTED
                elif any(verdict is False for verdict in verdicts) and not p.finished:
                    reason = Stop.STOPPED
                if p.finished or reason or p.generation % run.checkpoint_every == 0:
                    self._checkpoint(writers)
                if p.finished is Stop.SOLVED:
                    for reporter in self.reporters:
                        reporter.found_solution(row)
                if reason:
                    log.info("%s after generation %d", reason, row.generation)
            reason = reason or p.finished or Stop.GENERATION_LIMIT
            log.info("stopped at generation %d: %s", p.generation, reason)
            outcome = Outcome(
                p.generation,
                p.env_steps,
                p.seconds,
                p.eval_seconds,
                p.champion_fitness,
                eval_return,
                reason,
            )
        finally:
            for writer in writers:
                writer.close()
        for reporter in self.reporters:
            reporter.end_run(outcome)
        return outcome

    def _write_records(
        self,
        row: Row,
        recorded: Recorded,
        history_out: HistoryWriter,
        records: dict[str, CsvAppender],
    ) -> None:
        """The generation's history row and the algorithm's records of it."""
        for name, text in recorded.champion_files.items():
            with self._writing(name):
                store.atomic_write(self.run_dir / name, text.encode())
        with self._writing(rundir.HISTORY_FILE):
            history_out.write(row, recorded.values)
            for name, rows in recorded.rows.items():
                records[name].append(*rows)

    @contextmanager
    def _writing(self, what: str) -> Iterator[None]:
        """Turn a failed write (full disk, unwritable directory) into one clear `RunFailure`."""
        try:
            yield
        except OSError as exc:
            raise RunFailure(
                f"cannot write {what} in {self.run_dir}: {exc.strerror or exc}; {self._kept()}"
            ) from exc

    def _kept(self) -> str:
        """What a failed write leaves: the newest checkpoint this session wrote or resumed from.

        The session's own record, not a listing of the run directory, which may be gone (moved
        or deleted mid-run) while its checkpoints are intact where it went.
        """
        newest = self.newest_checkpoint
        if newest is None:
            return "no checkpoint was written yet"
        if not self.run_dir.is_dir():
            return f"the run directory is gone (moved or deleted?): its {newest.name} was intact"
        return f"{newest.name} is intact"

    def _checkpoint(self, writers: list[CsvAppender]) -> None:
        with self._writing(
            f"checkpoint {checkpoint.path_for(self.run_dir, self.progress.generation).name}"
        ):
            for writer in writers:
                writer.sync()
            path = checkpoint.save(
                self.run_dir,
                self.progress,
                self.algorithm,
                self.config.run.keep_checkpoints,
                self.pinned,
                self.verdicts,
            )
        self.newest_checkpoint = path
        log.debug("checkpoint %s", path.name)

    def _abandonable(self) -> AbstractContextManager[None]:
        """A block (an evaluation) that a stop signal abandons at once."""
        return nullcontext() if self.stop is None else self.stop.abandonable()

    def _save_champion(self) -> None:
        p = self.progress
        if p.champion is None:
            raise RuntimeError("no champion to save yet")
        meta = {
            "generation": p.champion_generation,
            "fitness": p.champion_fitness,
            "eval_return": p.champion_eval_return,
            "env": self.config.env.id,
            "algorithm": self.config.run.algorithm,
            "made_on": machine.record(),
        }
        with self._writing(rundir.CHAMPION_FILE):
            store.save_champion(self.run_dir, p.champion, meta)
