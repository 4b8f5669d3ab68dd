"""Checkpoints: everything the next generation needs, one verified file each.

The checkpoint rule: `checkpoints/gen-000010.evolve` is written at the end of generation 9, after
its history row, and resumes into generation 10. `gen-000000` is the initial state, written before
generation 0 runs. A checkpoint is written every `run.checkpoint_every` generations, at the end of a
run and when a run is interrupted; the newest `run.keep_checkpoints` intact ones are kept.

A checkpoint holds the algorithm's state (its arrays and its RNG state), the champion, the cumulative
counters (env steps, evaluations, seconds), the observation statistics of a normalising run, and
the history position (= its generation: the rows of `history.csv` and of the algorithm's record
files beyond it are dropped on resume and computed again, identically), the config its results
depend on (`pinned`: a resume from it refuses an edited `config.toml`), and the machine it was
made on (`machine.record`: a resume elsewhere warns that it will not be bit-identical).

A checkpoint is intact when its file verifies (`store.load`), its fields have the types and ranges
of `_FIELDS`, its generation is its name's and its algorithm the run's. A resume also reads its
values back through the invariants they keep (`evolve.invariants`): the algorithm's state (each
algorithm's `restore` states its own), the observation statistics (present exactly when the run
normalises) and the champion (the run's layout, finite, with a filter exactly when the run
normalises); one that breaks them is named in a warning and skipped. Only intact checkpoints
count toward `keep`: a broken file is never deleted, never what pushes an intact one out, and is
named in one warning (`Verdicts`); files numbered above the one just written are not this run's
line and are left alone (a resume has already warned about them).
"""

import logging
import math
import os
import re
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from evolve import invariants
from evolve.config.sections import show
from evolve.core import champion, machine, pinned, store
from evolve.core.algorithm import Algorithm
from evolve.core.rundir import CHECKPOINTS
from evolve.core.stop import Stop
from evolve.errors import UsageError
from evolve.policies.base import Representation
from evolve.policies.normalization import ObsStats

log = logging.getLogger("evolve.core.checkpoint")

_NAME = re.compile(r"^gen-(\d{6,})\.evolve$")
_LARGEST = 2**63 - 1


def _count(low: int) -> Callable[[Any], bool]:
    return lambda v: type(v) is int and low <= v <= _LARGEST


def _number(v: Any) -> bool:
    return type(v) in (int, float)


def _text(v: Any) -> bool:
    return type(v) is str


_FIELDS: dict[str, tuple[str, Callable[[Any], bool]]] = {
    "generation": ("an integer >= 0", _count(0)),
    "env_steps": ("an integer >= 0", _count(0)),
    "evaluations": ("an integer >= 0", _count(0)),
    "seconds": ("a finite number >= 0", lambda v: _number(v) and 0 <= v < math.inf),
    "eval_seconds": ("a finite number >= 0", lambda v: _number(v) and 0 <= v < math.inf),
    "champion_fitness": (
        "a finite number or null",
        lambda v: v is None or (_number(v) and math.isfinite(v)),
    ),
    "champion_generation": ("an integer >= -1", _count(-1)),
    "champion_evaluated": ("true or false", lambda v: type(v) is bool),
    "champion_eval_return": (
        "a finite number, NaN (a failed evaluation) or null",
        lambda v: v is None or (_number(v) and not math.isinf(v)),
    ),
    "finished": (
        '"" or why the run stopped ("solved", ...)',
        lambda v: type(v) is str and (v == "" or Stop.spelled(v) is not None),
    ),
    "algorithm": ("a string", lambda v: type(v) is str),
    "algorithm_state": ("an object", lambda v: type(v) is dict),
    "config": ("an object", lambda v: type(v) is dict),
    "made_on": ("an object of strings", lambda v: type(v) is dict and all(map(_text, v.values()))),
}
"""A checkpoint's fields: what each must be, and the test of it."""
_SINCE = {"eval_seconds", "config", "made_on"}  # fields older checkpoints lack


@dataclass
class SessionState:
    """What a session carries from one generation to the next, besides the algorithm's state.

    Its counters, champion and observation statistics at the start of generation `generation`:
    what a checkpoint holds of the session.
    """

    generation: int = 0
    env_steps: int = 0
    evaluations: int = 0
    seconds: float = 0.0
    eval_seconds: float = 0.0  # of `seconds`, those spent on held-out evaluations
    champion: dict[str, np.ndarray] | None = None  # the champion file's arrays
    champion_fitness: float = -math.inf
    champion_generation: int = -1
    champion_evaluated: bool = False
    champion_eval_return: float | None = None  # its latest held-out return
    finished: Stop | None = None  # why the run cannot go on; None while it can
    obs_stats: ObsStats | None = None  # with `policy.normalize_obs`: what training rollouts saw
    made_on: dict[str, str] | None = None  # the machine of the checkpoint it was restored from


class Verdicts:
    """What a session has found of its run's checkpoint files: intact, or what is wrong.

    Each verdict holds while the file's inode, size and mtime do, so the pruner reads each file
    once, not at every checkpoint, and names a broken one in one warning.
    """

    def __init__(self) -> None:
        self._found: dict[Path, tuple[tuple[int, int, int], str | None]] = {}

    @staticmethod
    def _key(path: Path) -> tuple[int, int, int]:
        info = path.lstat()
        return info.st_ino, info.st_size, info.st_mtime_ns

    def wrote(self, path: Path) -> None:
        """Note a checkpoint this session has just written (intact)."""
        self._found[path] = (self._key(path), None)

    def broken(self, path: Path, problem: str) -> None:
        """Note a checkpoint a resume found broken (and has named in a warning)."""
        try:
            self._found[path] = (self._key(path), problem)
        except OSError:  # gone since it was read
            self._found.pop(path, None)

    def intact(self, path: Path, algorithm: str) -> bool:
        """Whether the checkpoint at `path` is intact and `algorithm`'s (a warning if not)."""
        try:
            key = self._key(path)
        except OSError:  # gone since it was listed
            return False
        known = self._found.get(path)
        if known is not None and known[0] == key:
            return known[1] is None
        try:
            _, meta = _verified(path)
            if meta["algorithm"] != algorithm:
                raise store.CorruptFile(f"{path}: a checkpoint of {meta['algorithm']}")
            problem = None
        except store.CorruptFile as exc:
            problem = str(exc)
            log.warning("checkpoint %s; left in place and not counted", problem)
        self._found[path] = (key, problem)
        return problem is None


def path_for(run_dir: Path, generation: int) -> Path:
    """Where the checkpoint that resumes into `generation` lives."""
    return run_dir / CHECKPOINTS / f"gen-{generation:06d}.evolve"


def save(
    run_dir: Path,
    progress: SessionState,
    algorithm: Algorithm,
    keep: int,
    config: dict[str, Any],
    verdicts: Verdicts,
) -> Path:
    """Write the checkpoint of `progress` and `algorithm`, then keep the newest `keep` intact.

    Args:
        run_dir: the run directory.
        progress: the session's counters and champion.
        algorithm: the algorithm, whose `state()` is saved.
        keep: how many intact checkpoints to keep, this one included.
        config: what the run's results depend on (`pinned.record`).
        verdicts: what the session has found of its checkpoint files (updated).
    """
    arrays, algo_meta = algorithm.state()
    all_arrays = {f"algorithm.{k}": v for k, v in arrays.items()}
    for name, array in (progress.champion or {}).items():
        all_arrays[f"champion.{name}"] = array
    if progress.obs_stats is not None:
        all_arrays |= {f"obs_stats.{k}": v for k, v in progress.obs_stats.to_arrays().items()}
    meta: dict[str, Any] = {
        "generation": progress.generation,
        "env_steps": progress.env_steps,
        "evaluations": progress.evaluations,
        "seconds": progress.seconds,
        "eval_seconds": progress.eval_seconds,
        "champion_fitness": None if progress.champion is None else progress.champion_fitness,
        "champion_generation": progress.champion_generation,
        "champion_evaluated": progress.champion_evaluated,
        "champion_eval_return": progress.champion_eval_return,
        "finished": "" if progress.finished is None else progress.finished.value,
        "algorithm": algorithm.name,
        "algorithm_state": algo_meta,
        "config": config,
        "made_on": machine.record(),
    }
    path = path_for(run_dir, progress.generation)
    path.parent.mkdir(exist_ok=True)
    store.save(path, "checkpoint", all_arrays, meta)
    verdicts.wrote(path)
    _prune(run_dir, progress.generation, algorithm.name, keep, verdicts)
    return path


def _prune(run_dir: Path, newest: int, algorithm: str, keep: int, verdicts: Verdicts) -> None:
    """Delete the intact checkpoints below `newest` but the `keep - 1` newest of them.

    Broken ones are left in place and not counted; the ones above `newest` are left alone.
    """
    kept = 1
    for path in saved(run_dir):
        if _generation(path) >= newest or not verdicts.intact(path, algorithm):
            continue
        if kept < keep:
            kept += 1
        else:
            path.unlink(missing_ok=True)


def saved(run_dir: Path) -> list[Path]:
    """Checkpoint files of a run, newest first; `UsageError` if `checkpoints` is not a folder."""
    folder = run_dir / CHECKPOINTS
    if not os.path.lexists(folder):
        return []
    if folder.is_symlink() or not folder.is_dir():
        raise UsageError(f"{folder}: not a directory (a symlink or a file)")
    found = [(int(m.group(1)), p) for p in folder.iterdir() if (m := _NAME.match(p.name))]
    return [p for _, p in sorted(found, reverse=True)]


def _generation(path: Path) -> int:
    """The generation a checkpoint's name says it resumes into."""
    return int(_NAME.match(path.name).group(1))  # type: ignore[union-attr]


def _verified(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The arrays and metadata of a checkpoint that verifies, has `_FIELDS` right, fits its name.

    Raises `store.CorruptFile` naming the file and the first problem.
    """
    arrays, meta = store.load(path, "checkpoint")
    for key, (what, valid) in _FIELDS.items():
        if key not in meta and key in _SINCE:
            continue
        if key not in meta:
            raise store.CorruptFile(f"{path}: incomplete checkpoint (no {key})")
        if not valid(meta[key]):
            raise store.CorruptFile(f"{path}: {key} = {show(meta[key])}: must be {what}")
    if meta["generation"] != _generation(path):
        raise store.CorruptFile(f"{path}: its generation does not match its name")
    return arrays, meta


def _prefixed(arrays: dict[str, np.ndarray], prefix: str) -> dict[str, np.ndarray]:
    return {k.removeprefix(prefix): v for k, v in arrays.items() if k.startswith(prefix)}


def _check_layout(
    path: Path, state: dict[str, np.ndarray], fresh: dict[str, np.ndarray], fixed: bool
) -> None:
    """`store.CorruptFile` unless the arrays fit `fresh`, the state of the run's fresh algorithm.

    Each must have the kind of values and dimensions of the fresh array of its name, and with
    `fixed` (`Algorithm.fixed_state_shapes`) its shape too.
    """
    for name, array in state.items():
        expected = fresh.get(name)
        if expected is None:
            continue
        if array.dtype.kind != expected.dtype.kind or array.ndim != expected.ndim:
            problem = f"{array.dtype} of {array.ndim} dimensions"
        elif fixed and array.shape != expected.shape:
            problem = f"shape {array.shape}"
        else:
            continue
        raise store.CorruptFile(
            f"{path}: array algorithm.{name}: {problem}, where this run's layout has "
            f"{expected.dtype} of shape {expected.shape}"
        )


@contextmanager
def _part(path: Path, part: str) -> Iterator[None]:
    """A part of a checkpoint that breaks its invariants or lacks a value: `CorruptFile`.

    The message names the file, the part and the fault.
    """
    try:
        yield
    except ValueError as exc:  # invariants.BadState included: it names the value
        raise store.CorruptFile(f"{path}: {part}: {exc}") from exc
    except KeyError as exc:
        raise store.CorruptFile(f"{path}: {part}: incomplete (no {exc})") from exc
    except (TypeError, ArithmeticError, IndexError, AttributeError) as exc:
        raise store.CorruptFile(f"{path}: {part}: malformed ({type(exc).__name__}: {exc})") from exc


def _obs_stats(arrays: dict[str, np.ndarray], filter_dim: int | None) -> ObsStats | None:
    """The saved statistics, which a normalising run's checkpoint has, and only its."""
    if filter_dim is None:
        if arrays:
            raise invariants.BadState("saved, but the run does not normalise observations")
        return None
    if not arrays:
        raise invariants.BadState("none saved, but the run normalises observations")
    return ObsStats.from_arrays(arrays, filter_dim)


def _champion(
    arrays: dict[str, np.ndarray],
    meta: dict[str, Any],
    representation: Representation[Any],
    filter_dim: int | None,
) -> dict[str, np.ndarray] | None:
    """The saved champion, checked as `champion.playable` checks a champion file's arrays.

    A checkpoint has one exactly when it records a champion fitness, and it is of a generation
    the checkpoint has run: what a resume writes to `champion.evolve` is a champion a run makes.
    """
    fitness, made = meta["champion_fitness"], meta["champion_generation"]
    if fitness is None:
        if arrays:
            raise invariants.BadState("arrays saved, but champion_fitness is null")
        return None
    if not arrays:
        raise invariants.BadState(f"champion_fitness is {fitness}, but no arrays are saved")
    if not 0 <= made < meta["generation"]:
        raise invariants.BadState(
            f"champion_generation = {made}: must be one of the {meta['generation']} generations run"
        )
    champion.playable(arrays, representation, filter_dim)
    return arrays


def _read(
    path: Path,
    algorithm: Algorithm,
    config: dict[str, Any],
    fresh: dict[str, np.ndarray],
    filter_dim: int | None,
) -> SessionState:
    """Restore `algorithm` from a checkpoint and return its progress.

    `fresh` is the algorithm's state before any restore, the layout the arrays must fit;
    `filter_dim` as in `restore_latest`. Raises `store.CorruptFile` for a broken checkpoint,
    `UsageError` if `config` is not its record.
    """
    arrays, meta = _verified(path)
    if "config" in meta:  # first: an edited run.algorithm is named as the edit it is
        pinned.check(meta["config"], config, path.parent.parent, path)
    if meta["algorithm"] != algorithm.name:
        raise store.CorruptFile(
            f"{path}: a checkpoint of {meta['algorithm']}, not {algorithm.name}"
        )
    state = _prefixed(arrays, "algorithm.")
    _check_layout(path, state, fresh, algorithm.fixed_state_shapes)
    fitness = meta["champion_fitness"]
    with _part(path, "algorithm state"):
        algorithm.restore(state, meta["algorithm_state"])
    with _part(path, "obs_stats"):
        obs_stats = _obs_stats(_prefixed(arrays, "obs_stats."), filter_dim)
    with _part(path, "champion"):
        best = _champion(_prefixed(arrays, "champion."), meta, algorithm.representation, filter_dim)
    return SessionState(
        generation=meta["generation"],
        env_steps=meta["env_steps"],
        evaluations=meta["evaluations"],
        seconds=float(meta["seconds"]),
        eval_seconds=float(meta.get("eval_seconds", 0.0)),
        champion=best,
        champion_fitness=-math.inf if fitness is None else float(fitness),
        champion_generation=meta["champion_generation"],
        champion_evaluated=meta["champion_evaluated"],
        champion_eval_return=meta["champion_eval_return"],
        finished=Stop.spelled(meta["finished"]),
        obs_stats=obs_stats,
        made_on=meta.get("made_on"),
    )


def recorded_config(run_dir: Path) -> tuple[dict[str, Any], Path] | None:
    """The config record (`pinned.record`) of the run's newest checkpoint that verifies.

    Returns the record and that checkpoint's path; None when the run has no checkpoint that
    verifies, or its newest is older than the record. Broken ones are named in a warning.
    """
    for path in saved(run_dir):
        try:
            _, meta = _verified(path)
        except store.CorruptFile as exc:
            log.warning("skipping checkpoint %s", exc)
            continue
        return (meta["config"], path) if "config" in meta else None
    return None


def restore_latest(
    run_dir: Path,
    algorithm: Algorithm,
    config: dict[str, Any],
    filter_dim: int | None = None,
    verdicts: Verdicts | None = None,
) -> SessionState | None:
    """Restore `algorithm` from the newest intact checkpoint and return its progress.

    Broken checkpoints are named in a warning and skipped, and noted in `verdicts` (the session's:
    its pruning does not name them again); with none intact, `UsageError`. None when the run
    has no checkpoint at all yet (it stopped before its first was written).
    `config` is what the resumed run's results depend on (`pinned.record`): a checkpoint
    recording another is a `UsageError` naming the key. `filter_dim` is the observation length
    of a normalising run (its statistics and its champion's filter hold that many values); None
    for a run that does not normalise, whose checkpoints hold neither.
    """
    paths = saved(run_dir)
    if not paths:
        return None
    fresh, _ = algorithm.state()  # before a restore that fails half-way can change it
    for path in paths:
        try:
            return _read(path, algorithm, config, fresh, filter_dim)
        except store.CorruptFile as exc:
            log.warning("skipping checkpoint %s", exc)
            if verdicts is not None:
                verdicts.broken(path, str(exc))
    raise UsageError(f"run {run_dir.name}: no intact checkpoint in {run_dir / CHECKPOINTS}")
