"""Running a resolved config in its run directory: config file, log, evaluator and session."""

import logging
import os
import traceback
from collections.abc import Sequence
from pathlib import Path

from evolve.config import Config, dumps
from evolve.core import lock, logs, rundir, selected, store
from evolve.core.session import Outcome, Reporter, Session
from evolve.core.signals import GracefulStop
from evolve.envs import EnvInfo
from evolve.envs.lockstep import stepping
from evolve.errors import EnvFault, RunFailure, UsageError
from evolve.evaluation import Evaluator, Setup
from evolve.version import __version__

log = logging.getLogger("evolve.runner")


def useful_workers(cfg: Config, setup: Setup) -> int:
    """`evaluation.workers`, but no more than an evaluation can keep busy; warns above the cores.

    That is one per candidate of a generation (and its center), or per held-out block: a Ray
    started for `--workers 3000` on a population of 4 would otherwise hold 3000 actors.
    """
    ev, cls = cfg.evaluation, selected.algorithm_class(cfg)
    n_params = int(getattr(setup.representation, "n_params", 0))
    blocks = cfg.run.eval_episodes // cfg.run.eval_block if cfg.run.eval_block else 1
    useful = min(ev.workers, max(cls.population_size(cfg.algorithm, n_params) + 1, blocks))
    cores = os.cpu_count() or 1
    if ev.backend != "serial" and not ev.ray_address and ev.workers > cores:
        log.warning(
            "evaluation.workers = %d on %d cores: more than one per core only adds overhead "
            "(%d used at most: what an evaluation can keep busy)",
            ev.workers,
            cores,
            useful,
        )
    return useful


def open_evaluator(cfg: Config, info: EnvInfo) -> Evaluator:
    """The evaluator of a resolved config: its workers' setup, backend and chunking."""
    ev = cfg.evaluation
    setup = selected.setup_for(cfg, info)
    return Evaluator(
        setup,
        ev.backend,
        useful_workers(cfg, setup),
        ev.chunks_per_worker,
        ev.chunk_timeout,
        ev.retries,
        ev.ray_address,
    )


def execute(
    cfg: Config,
    info: EnvInfo,
    run_dir: Path,
    reporters: Sequence[Reporter] = (),
    stop: GracefulStop | None = None,
    resume: bool = False,
) -> Outcome:
    """Run (or resume) a resolved config in its run directory, until the session stops.

    Holds the run's writer lock throughout (`lock.writing`: a second writer is refused), writes
    `config.toml` (on a resume, once its checkpoint is restored), logs to `run.log` (the workers'
    records included), starts the evaluator's workers for the whole session and stops them at the
    end, whatever happens.
    """
    with lock.writing(run_dir):
        return _execute(cfg, info, run_dir, reporters, stop, resume)


def _execute(
    cfg: Config,
    info: EnvInfo,
    run_dir: Path,
    reporters: Sequence[Reporter],
    stop: GracefulStop | None,
    resume: bool,
) -> Outcome:
    if not resume:
        store.atomic_write(run_dir / rundir.CONFIG_FILE, dumps(cfg).encode())
    with logs.run_log(run_dir) as logger:
        logger.info(
            "evolve %s: %s %s of %s with %s",
            __version__,
            "resume" if resume else "run",
            run_dir.name,
            cfg.env.id,
            cfg.run.algorithm,
        )
        logger.info("%s steps as %s", cfg.env.id, stepping(info, cfg.evaluation.vector_env))
        try:
            with open_evaluator(cfg, info) as evaluator:
                if stop is not None:
                    stop.on_emergency(evaluator.kill)
                session = Session(cfg, run_dir, evaluator, reporters, stop)
                if resume:
                    session.resume()  # refuses a limit below what is done: config.toml stays
                    store.atomic_write(run_dir / rundir.CONFIG_FILE, dumps(cfg).encode())
                return session.run()
        except EnvFault as fault:
            logger.error("%s\n%s", fault, fault.traceback_text)
            raise
        except (UsageError, RunFailure) as failure:
            logger.error("%s", failure)
            raise
        except Exception:
            logger.error("unexpected failure\n%s", traceback.format_exc())
            raise
