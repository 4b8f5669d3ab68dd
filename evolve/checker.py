"""`check_algorithm`: the contract every algorithm keeps, as one function anyone can call.

In the spirit of Gymnasium's `check_env`: the test suite calls it for every registered algorithm,
and an algorithm of your own can be checked the same way before you trust its runs:

>>> import evolve
>>> evolve.check_algorithm(MyAlgorithm)  # doctest: +SKIP

It checks, on tiny budgets of CartPole-v1 (or the env you name): `ask` gives a batch its
representation accepts, finite, and the same one until `tell`; the same seed gives the same
candidates and another seed others; NaN (failed) candidates and all-NaN generations do not break
it; `start_groups` gives every candidate a start group under each `evaluation.starts` it can
play, two candidates a group under "pairs"; `record()` gives only the columns and files its
`records` declare; its `state()` survives the checkpoint format (JSON metadata and arrays, no
pickle) and a restored copy goes on exactly as the original; a run interrupted and resumed
equals a run that never stopped, and a run on 2 worker processes, in 3 chunks each, equals a
serial one, history and champion alike (with the `evaluation.starts` of `overrides`, or the
algorithm's own).
A broken clause raises `ContractError` naming it, with what the algorithm's code raised, if it
raised, as its cause.
"""

import csv
import dataclasses
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from evolve import api
from evolve.config import Config, resolve
from evolve.config.sections import playable_starts
from evolve.core import seeding, selected, store
from evolve.core.algorithm import Algorithm, Needs, Recorded, Records
from evolve.core.registry import ALGORITHMS
from evolve.core.session import generation_inputs
from evolve.evaluation import Evaluator
from evolve.policies.base import Batch, Representation


class ContractError(AssertionError):
    """An algorithm broke a clause of the contract (the message names it)."""


def _require(condition: bool, clause: str) -> None:
    if not condition:
        raise ContractError(clause)


@contextmanager
def _clause(clause: str) -> Iterator[None]:
    """A fault raised in the block breaks `clause`: a `ContractError` naming it and the fault.

    Whatever the algorithm's code raises (a ValueError of a badly shaped batch, a TypeError, a
    `CorruptFile` of a state that is no checkpoint) is its failure of that clause, not the
    checker's; the original stays attached as the cause.
    """
    try:
        yield
    except ContractError:
        raise
    except Exception as exc:
        raise ContractError(f"{clause} ({type(exc).__name__}: {exc})") from exc


@contextmanager
def _registered(cls: type[Algorithm]) -> Iterator[None]:
    """`cls` in the registry while the block runs (added for the block if it was not there)."""
    added = cls.name not in ALGORITHMS.entries
    if added:
        with _clause("its name can name an algorithm"):
            ALGORITHMS.register(cls)
    elif ALGORITHMS[cls.name] is not cls:
        raise ContractError(f"another algorithm is registered as {cls.name!r}")
    try:
        yield
    finally:
        if added:
            ALGORITHMS.unregister(cls.name)


def _rows(representation: "Representation[Any]", batch: Batch) -> list[dict[str, np.ndarray]]:
    return [representation.champion_arrays(batch, i) for i in range(len(batch))]


def _same(a: list[dict[str, np.ndarray]], b: list[dict[str, np.ndarray]]) -> bool:
    return len(a) == len(b) and all(
        x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)
        for x, y in zip(a, b, strict=True)
    )


def _history(run_dir: Path) -> list[list[str]]:
    with open(run_dir / "history.csv", newline="") as f:
        rows = list(csv.reader(f))
    seconds = rows[0].index("seconds")
    return [row[:seconds] + row[seconds + 1 :] for row in rows]


class _Fixture:
    """An algorithm's config, representation and an in-process evaluator, for the unit clauses."""

    def __init__(self, cls: type[Algorithm[Any]], config: Config) -> None:
        self.cls, self.config = cls, config
        self.config, self.info = resolve(config)
        self.setup = selected.setup_for(self.config, self.info)
        self.representation = self.setup.representation
        self.evaluator = Evaluator(self.setup, "serial", 1, 1)

    def new(self, seed: int = 0) -> Algorithm:
        rng = seeding.algorithm_generator(seed)
        with _clause("it is made from its settings, representation and generator"):
            return self.cls(self.config.algorithm, self.representation, rng)

    def asked(self, algorithm: Algorithm) -> list[dict[str, np.ndarray]]:
        with _clause("ask() gives a batch its representation accepts (numbers, of its shape)"):
            return _rows(self.representation, self.representation.batch(algorithm.ask()))

    def step(self, algorithm: Algorithm, generation: int, failed: slice | None = None) -> None:
        """Evaluate `algorithm`'s candidates as a session would, and tell it the fitness."""
        batch, asked, seeds, options = generation_inputs(self.config, algorithm, generation, None)
        evaluation = self.evaluator.evaluate(batch, seeds, options).rows(0, asked)
        if failed is not None:
            evaluation.fitness[failed] = np.nan
            evaluation.failed[failed] = True
        algorithm.tell(evaluation.fitness, evaluation)


def _check_units(fixture: _Fixture) -> None:
    rep = fixture.representation
    algorithm = fixture.new()
    first = fixture.asked(algorithm)
    _require(len(first) >= 1, "ask() gives at least one candidate")
    _require(
        all(np.isfinite(a).all() for row in first for a in row.values() if a.dtype.kind == "f"),
        "ask() gives finite candidates",
    )
    _require(_same(first, fixture.asked(algorithm)), "ask() gives the same candidates until tell")
    _check_center(rep, algorithm)
    _check_start_groups(fixture.cls, len(first))
    _require(_same(first, fixture.asked(fixture.new())), "the same seed gives the same candidates")
    _require(not _same(first, fixture.asked(fixture.new(1))), "another seed gives others")

    with _clause("tell() takes failed (NaN) candidates, even a whole generation of them"):
        fixture.step(algorithm, 0, failed=slice(None, None, 2))
        fixture.step(algorithm, 1, failed=slice(None))
    _check_record(algorithm)
    after = fixture.asked(algorithm)
    _require(
        all(np.isfinite(a).all() for row in after for a in row.values() if a.dtype.kind == "f"),
        "failed (NaN) candidates, even a whole generation of them, leave the next ask finite",
    )

    saved_arrays, saved_meta = _checkpointed(algorithm)
    copy = fixture.new(seed=12345)
    with _clause("restore() takes back what state() gave"):
        copy.restore(saved_arrays, saved_meta)
    _require(_same(fixture.asked(copy), after), "a restored state() asks what the original asks")
    for generation in (2, 3):
        with _clause("a restored state() goes on exactly as the original"):
            fixture.step(algorithm, generation)
            fixture.step(copy, generation)
        _require(
            _same(fixture.asked(copy), fixture.asked(algorithm)),
            "a restored state() goes on exactly as the original",
        )


def _check_record(algorithm: Algorithm) -> None:
    """`record()` gives a `Recorded` of the columns and files its `records` declares."""
    clause = "record() gives a Recorded of the columns and files its records declare"
    with _clause(clause):
        recorded = algorithm.record(0)
    declared = algorithm.records
    _require(
        isinstance(declared, Records)
        and isinstance(recorded, Recorded)
        and set(recorded.values) <= set(declared.columns)
        and set(recorded.rows) <= set(declared.files),
        clause,
    )


def _check_start_groups(cls: type[Algorithm[Any]], asked: int) -> None:
    """`start_groups` numbers each candidate's group from 0, two candidates a group for pairs."""
    for setting in playable_starts(cls):
        clause = f"start_groups({setting!r}, {asked}) gives each candidate a group from 0 up"
        with _clause(clause):
            groups = np.asarray(cls.start_groups(setting, asked))
        _require(groups.shape == (asked,) and groups.dtype.kind in "iu", clause)
        _require(set(groups.tolist()) == set(range(int(groups.max()) + 1)), clause)
        if setting == "pairs":
            sizes = np.bincount(groups)
            _require(bool((sizes == 2).all()), "start_groups('pairs') puts two candidates a group")


def _check_center(rep: "Representation[Any]", algorithm: Algorithm) -> None:
    """`center()` is None, or one finite candidate its representation accepts."""
    clause = "center() is None or one finite candidate its representation accepts"
    with _clause(clause):
        center = algorithm.center()
        if center is None:
            return
        rows = _rows(rep, rep.batch(center))
    finite = all(np.isfinite(a).all() for row in rows for a in row.values() if a.dtype.kind == "f")
    _require(len(rows) == 1 and finite, clause)


def _checkpointed(algorithm: Algorithm) -> tuple[dict[str, np.ndarray], Any]:
    """The algorithm's `state()`, written as a checkpoint is and read back (arrays, metadata)."""
    with _clause("state() survives a checkpoint: JSON metadata, arrays of numbers or strings"):
        arrays, meta = algorithm.state()
        data = store.encode("checkpoint", arrays, {"state": meta})
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "state.evolve"
            path.write_bytes(data)
            saved_arrays, saved_meta = store.load(path, "checkpoint")
    return saved_arrays, saved_meta["state"]


def _check_runs(name: str, overrides: Mapping[str, Any], directory: Path) -> None:
    def run(run_name: str, **changes: Any) -> Path:
        cfg = api.make_config(None, {**overrides, **changes})
        return api.run(cfg, name=run_name, directory=directory).path

    def outcome(run_dir: Path) -> tuple[list[list[str]], bytes]:
        return _history(run_dir), (run_dir / "champion.evolve").read_bytes()

    with _clause("a serial run ends with a history and a champion"):
        expected = outcome(run("serial", **{"evaluation.backend": "serial"}))
    chunked = {"evaluation.workers": 2, "evaluation.chunks_per_worker": 3}
    with _clause("a run on 2 worker processes ends with a history and a champion"):
        pooled = outcome(run("pooled", **{"evaluation.backend": "process", **chunked}))
    _require(
        pooled == expected,
        "a run on 2 worker processes, in 3 chunks each, equals a serial run (history and champion)",
    )
    generations = int(overrides["run.generations"])
    with _clause("a run resumed from its checkpoint ends with a history and a champion"):
        split = run("split", **{"run.generations": generations // 2, "evaluation.workers": 1})
        api.resume(split, generations=generations, workers=3)
        resumed = outcome(split)
    _require(
        resumed == expected, "a run resumed from its checkpoint equals a run that never stopped"
    )


def check_algorithm(
    cls: type[Algorithm],
    env: str = "CartPole-v1",
    overrides: Mapping[str, Any] | None = None,
    directory: str | Path | None = None,
) -> None:
    """Check that an algorithm keeps evolve's contract; `ContractError` names a broken clause.

    Args:
        cls: the algorithm class (registered for the check if it is not already).
        env: the env its tiny runs use.
        overrides: `{"section.key": value}` for its runs (e.g. a small population).
        directory: where the runs are written (default: a temporary directory, removed after).
    """
    if not (isinstance(cls, type) and issubclass(cls, Algorithm)):
        raise ContractError(f"the class checked is an evolve.Algorithm subclass (not {cls!r})")
    _require(isinstance(cls.needs, Needs), f"needs is a Needs (not {cls.needs!r})")
    settings_cls = getattr(cls, "Settings", None)
    _require(
        isinstance(settings_cls, type) and dataclasses.is_dataclass(settings_cls),
        f"Settings is a dataclass, its config section (not {settings_cls!r})",
    )
    settings = {
        "run.algorithm": cls.name,
        "env.id": env,
        "env.max_episode_steps": 60,
        "evaluation.episodes": 2,
        "run.generations": 4,
        "run.checkpoint_every": 2,
        "run.eval_every": 2,
        "run.eval_episodes": 3,
        "run.target": float("inf"),
        **(overrides or {}),
    }
    with _registered(cls):
        with _clause("its default settings make a valid config"):
            config = api.make_config(None, settings)
        with _clause("representation_for() gives its candidates' representation for the config"):
            fixture = _Fixture(cls, config)
        try:
            _check_units(fixture)
        finally:
            fixture.evaluator.close()
        if directory is None:
            with tempfile.TemporaryDirectory() as tmp:
                _check_runs(cls.name, settings, Path(tmp))
        else:
            _check_runs(cls.name, settings, Path(directory))
