"""Running a resolved config in its run directory: config file, log, evaluator and session."""

import traceback
from collections.abc import Sequence
from pathlib import Path

from evolve import __version__
from evolve.config import Config, dumps
from evolve.core import lock, logs, rundir, store
from evolve.core.reporters import Reporter
from evolve.core.session import Outcome, Session
from evolve.core.signals import GracefulStop
from evolve.envs import EnvInfo
from evolve.errors import EnvFault, RunFailure, UsageError
from evolve.evaluation import Evaluator, Setup


def open_evaluator(cfg: Config, info: EnvInfo) -> Evaluator:
    """The evaluator of a resolved config: its workers' setup, backend and chunking."""
    ev = cfg.evaluation
    return Evaluator(
        Setup.from_config(cfg, info),
        ev.backend,
        ev.workers,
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
    `config.toml`, logs to `run.log` (the workers' records included), starts the evaluator's
    workers for the whole session and stops them at the end, whatever happens.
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
        try:
            with open_evaluator(cfg, info) as evaluator:
                if stop is not None:
                    stop.on_emergency(evaluator.kill)
                session = Session(cfg, run_dir, evaluator, reporters, stop)
                if resume:
                    session.resume()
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
