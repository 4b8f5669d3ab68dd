"""`history.csv`: one row per generation, appended and flushed as each generation ends.

Floats are written with `repr`, so a history read back is bit-identical to the one computed; an
empty cell means "not measured" (e.g. `eval_return` on generations without a held-out evaluation).
"""

import csv
import math
import os
from dataclasses import astuple, dataclass, fields
from pathlib import Path
from typing import TextIO

import numpy as np

from evolve.errors import UsageError
from evolve.store import atomic_write

COLUMNS = (
    "generation",
    "env_steps",
    "evaluations",
    "seconds",
    "best",
    "mean",
    "median",
    "std",
    "min",
    "failed",
    "eval_return",
)


@dataclass(frozen=True)
class Row:
    """One generation's record (`seconds`, `env_steps` and `evaluations` are cumulative)."""

    generation: int
    env_steps: int
    evaluations: int
    seconds: float
    best: float
    mean: float
    median: float
    std: float
    min: float
    failed: int
    eval_return: float | None


assert tuple(f.name for f in fields(Row)) == COLUMNS


def statistics(fitness: np.ndarray) -> dict[str, float]:
    """best/mean/median/std/min over the valid (non-NaN) fitness values; NaN if none is valid."""
    valid = fitness[~np.isnan(fitness)]
    if valid.size == 0:
        return dict.fromkeys(("best", "mean", "median", "std", "min"), math.nan)
    return {
        "best": float(valid.max()),
        "mean": float(valid.mean()),
        "median": float(np.median(valid)),
        "std": float(valid.std()),
        "min": float(valid.min()),
    }


def _cell(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


class HistoryWriter:
    """Appends rows to a run's `history.csv`, writing the header first if the file is new."""

    def __init__(self, path: Path) -> None:
        new = not path.exists() or path.stat().st_size == 0
        self._file: TextIO = open(path, "a", newline="")
        self._csv = csv.writer(self._file)
        if new:
            self._csv.writerow(COLUMNS)
            self._file.flush()

    def append(self, row: Row) -> None:
        """Write one row and flush it, so readers see it while the run goes on."""
        self._csv.writerow([_cell(v) for v in astuple(row)])
        self._file.flush()

    def sync(self) -> None:
        """Make the rows written so far durable (before a checkpoint that counts on them)."""
        os.fsync(self._file.fileno())

    def close(self) -> None:
        """Close the file."""
        self._file.close()


def read(path: Path) -> list[dict[str, str]]:
    """The rows of a history file as dicts of strings (header keys)."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def truncate(path: Path, rows: int) -> None:
    """Keep the header and the first `rows` rows (a resume drops what it will compute again)."""
    with open(path, newline="") as f:
        lines = f.read().splitlines(keepends=True)
    kept = lines[: rows + 1]
    if len(kept) < rows + 1 or not kept[-1].endswith("\n"):
        raise UsageError(f"{path}: has fewer than the {rows} rows its checkpoint expects")
    atomic_write(path, "".join(kept).encode())
