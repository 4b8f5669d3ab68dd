"""`history.csv`: one row per generation, appended and flushed as each generation ends.

Floats are written with `repr`, so a history read back is bit-identical to the one computed; an
empty cell means "not measured" (e.g. `eval_return` on generations without a held-out evaluation).
Rows are generations 0, 1, 2, ... in order: a file whose rows are duplicated or out of order (as
two writers at once would leave it) is refused naming its line, never read or resumed from. The
file is opened by `safe_files` (a regular file, no symlink, at most `MAX_BYTES`).
"""

import csv
import io
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import astuple, dataclass, fields
from pathlib import Path
from typing import TextIO

import numpy as np

from evolve import safe_files
from evolve.core.store import atomic_write
from evolve.errors import UsageError

MAX_BYTES = 256 << 20
"""The largest history file read (256 MiB: over a million generations' rows)."""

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

X_AXES = {
    "generation": "generation",
    "env_steps": "training env steps (cumulative)",
    "seconds": "wall-clock time (s, cumulative)",
}
"""The x axes a figure can have: cumulative history column -> axis label (with units)."""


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


if tuple(f.name for f in fields(Row)) != COLUMNS:
    raise ImportError("history.Row and history.COLUMNS disagree")


def statistics(fitness: np.ndarray) -> dict[str, float]:
    """best/mean/median/std/min over the valid (non-NaN) fitness values; NaN if none is valid."""
    valid = fitness[~np.isnan(fitness)]
    if valid.size == 0:
        return dict.fromkeys(("best", "mean", "median", "std", "min"), math.nan)
    ordered = np.sort(valid)  # np.median's own arithmetic, without its import of numpy.ma
    half = len(ordered) // 2
    median = ordered[half] if len(ordered) % 2 else (ordered[half - 1] + ordered[half]) / 2
    return {
        "best": float(valid.max()),
        "mean": float(valid.mean()),
        "median": float(median),
        "std": float(valid.std()),
        "min": float(valid.min()),
    }


def _cell(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


class CsvAppender:
    """Appends rows to a CSV file, writing the header first if the file is new; flushes each row."""

    def __init__(self, path: Path, header: Sequence[str]) -> None:
        self._file: TextIO = safe_files.open_append(path)
        self._csv = csv.writer(self._file)
        if os.fstat(self._file.fileno()).st_size == 0:
            self._csv.writerow(header)
            self._file.flush()

    def append(self, *rows: Sequence[object]) -> None:
        """Write rows and flush them, so readers see them while the run goes on."""
        self._csv.writerows([[_cell(v) for v in row] for row in rows])
        self._file.flush()

    def sync(self) -> None:
        """Make the rows written so far durable (before a checkpoint that counts on them)."""
        os.fsync(self._file.fileno())

    def close(self) -> None:
        """Close the file."""
        self._file.close()


class HistoryWriter(CsvAppender):
    """`history.csv`: the standard columns, then the algorithm's own (e.g. NEAT's `species`)."""

    def __init__(self, path: Path, extra: Sequence[str] = ()) -> None:
        super().__init__(path, (*COLUMNS, *extra))
        self.extra = tuple(extra)

    def write(self, row: Row, values: Mapping[str, object] | None = None) -> None:
        """Append one generation's row with the values of the extra columns."""
        values = values or {}
        self.append([*astuple(row), *(values.get(c) for c in self.extra)])


def _read(path: Path) -> str:
    """The complete lines of a history file (a last line without its newline is being written)."""
    try:
        text = safe_files.read_bytes(path, MAX_BYTES).decode()
    except UnicodeDecodeError as exc:
        raise UsageError(f"{path}: cannot read: {exc}") from exc
    return text[: text.rfind("\n") + 1]


def _out_of_sequence(path: Path, line: int, generation: object, expected: int) -> UsageError:
    return UsageError(
        f"{path}, line {line}: generation {generation} where {expected} was expected "
        "(rows duplicated or out of order)"
    )


def read_columns(path: Path, allow_empty: bool = False) -> dict[str, np.ndarray]:
    """Every column of a history file as float64 arrays (NaN for empty cells).

    A last line without its newline is still being written and is left out, so a run in progress
    reads cleanly. A missing file, a foreign header, a cell that is not a number, rows that are
    not generations 0, 1, 2, ... in order, or (unless `allow_empty`) no row at all is a
    `UsageError` naming the file.
    """
    if allow_empty and not os.path.lexists(path):
        return {name: np.zeros(0) for name in COLUMNS}
    try:
        complete = _read(path)
    except safe_files.UnsafeFile as exc:
        if exc.missing:
            raise UsageError(f"{path}: missing (no generation has ended yet)") from exc
        raise
    reader = csv.DictReader(io.StringIO(complete, newline=""))
    header = reader.fieldnames or []
    missing = [name for name in COLUMNS if name not in header]
    if missing:
        raise UsageError(f"{path}: not a history file (no column {missing[0]!r})")
    values: dict[str, list[float]] = {name: [] for name in header}
    for line, row in enumerate(reader, start=2):
        for name in header:
            cell = row.get(name)
            try:
                values[name].append(math.nan if cell in ("", None) else float(cell))
            except ValueError as exc:
                raise UsageError(f"{path}, line {line}: {name} = {cell!r}: not a number") from exc
        if values["generation"][-1] != line - 2:
            raise _out_of_sequence(path, line, row.get("generation"), line - 2)
    if not values["generation"] and not allow_empty:
        raise UsageError(f"{path}: no generations recorded yet")
    return {name: np.asarray(column, dtype=np.float64) for name, column in values.items()}


def truncate(path: Path, generations: int, expect_rows: int | None = None) -> None:
    """Keep the header and the rows of generations before `generations`.

    A resume computes the rest again. With `expect_rows` (history.csv: one row per generation),
    the rows kept must be generations 0, 1, 2, ... in order, and at least `expect_rows` of them;
    otherwise a `UsageError` names the file (and the line). Without it (an algorithm's record
    file, several rows per generation), a missing file is no row.
    """
    if not os.path.lexists(path) and not expect_rows:
        return
    lines = _read(path).splitlines(keepends=True)
    kept = lines[:1]
    for number, line in enumerate(lines[1:], start=2):
        cell = line.split(",", 1)[0]
        if not cell.isdigit() or int(cell) >= generations:
            break
        if expect_rows is not None and int(cell) != number - 2:
            raise _out_of_sequence(path, number, cell, number - 2)
        kept.append(line)
    if expect_rows is not None and len(kept) - 1 < expect_rows:
        raise UsageError(f"{path}: has fewer than the {expect_rows} rows its checkpoint expects")
    atomic_write(path, "".join(kept).encode())
