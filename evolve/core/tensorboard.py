"""TensorBoard event files of a run, written as each generation ends (`--tensorboard DIR`).

A run's events go to `DIR/NAME/` (NAME: the run directory's name), so that `tensorboard --logdir
DIR` lists every run as SB3's `tensorboard_log` and CleanRL's `runs/` do. Every history column is
a scalar twice: `by_generation/COLUMN` at step = generation, as evolution is read, and
`by_env_steps/COLUMN` at step = the training env steps so far, the x axis of SB3's and CleanRL's
curves (TensorBoard plots a scalar against its step only, so each axis needs its own tags).
Beside the columns: `steps_per_second` (training and held-out env steps per wall-clock second
over the generation), the algorithm's own columns (NEAT's `species`), and the histogram
`by_generation/fitness` of the values the row summarises. Empty and NaN cells are left out.

A session writes its own event file (never appending to another) and fsyncs it after each
generation. A resumed run continues the same curves: before its first event, the events of the
generations it computes again (those written after the checkpoint it resumes from, before the
interruption) are cut off the end of the older files, and so is a record torn by a crash.

The writer is tensorboardX's synchronous `EventsWriter` (no TensorFlow, no torch), the optional
extra `evolve-gym[tensorboard]`.
"""

import math
import numbers
import os
import struct
import time
from dataclasses import astuple
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeGuard

import numpy as np

from evolve.core.history import COLUMNS, Row
from evolve.core.reporters import Reporter
from evolve.errors import ArgumentError, UsageError

if TYPE_CHECKING:
    from evolve.core.session import Outcome, Session

EXTRA = "pip install 'evolve-gym[tensorboard]'"
GENERATION, ENV_STEPS = "by_generation", "by_env_steps"
EVENT_FILES = "events.out.tfevents.*"
_HEADER = struct.Struct("<QI")  # a record: length, its masked crc32c; data, its masked crc32c
_FOOTER = struct.Struct("<I")


def _tensorboardx() -> Any:
    """The tensorboardX modules used, or the one line saying which extra to install."""
    try:
        import tensorboardX.event_file_writer
        import tensorboardX.proto.event_pb2
        import tensorboardX.proto.summary_pb2
        import tensorboardX.record_writer
        import tensorboardX.summary
    except ImportError as exc:
        raise UsageError(f"TensorBoard event files need tensorboardX: {EXTRA}") from exc
    return tensorboardX


def _stale(event: Any, generation: int, env_steps: int) -> bool:
    """Whether an event is of generation `generation` or later (a resume writes it again)."""
    for value in event.summary.value:
        if value.tag.startswith(ENV_STEPS + "/"):
            return bool(event.step > env_steps)  # every generation adds env steps
        if value.tag.startswith(GENERATION + "/"):
            return bool(event.step >= generation)
    return False


def cut_stale(directory: Path, generation: int, env_steps: int) -> None:
    """Cut each event file of `directory` before its first event of `generation` or later.

    `env_steps`: the training env steps of the generations before it. A record that does not
    read back whole (torn by a crash, or altered) is cut too, with what follows it.
    """
    tbx = _tensorboardx()
    crc = tbx.record_writer.masked_crc32c
    for path in sorted(directory.glob(EVENT_FILES)):
        data = path.read_bytes()
        offset = 0
        while offset + _HEADER.size <= len(data):
            length, length_crc = _HEADER.unpack_from(data, offset)
            start = offset + _HEADER.size
            end = start + length + _FOOTER.size
            if crc(data[offset : offset + 8]) != length_crc or end > len(data):
                break
            payload = data[start : start + length]
            if crc(payload) != _FOOTER.unpack_from(data, start + length)[0]:
                break
            event = tbx.proto.event_pb2.Event.FromString(payload)
            if _stale(event, generation, env_steps):
                break
            offset = end
        if offset < len(data):
            os.truncate(path, offset)


def _finite(value: object) -> TypeGuard[numbers.Real]:
    """A number (numpy's too) that is neither NaN nor infinite; not an empty cell."""
    return isinstance(value, numbers.Real) and math.isfinite(value)


class TensorBoard(Reporter):
    """Writes a run's TensorBoard event files as it goes, into `logdir/NAME/`.

    Args:
        logdir: the folder of every run's event files (`tensorboard --logdir` it).

    Raises:
        UsageError: tensorboardX is not installed (the line names the extra).
    """

    def __init__(self, logdir: str | os.PathLike[str] = "runs") -> None:
        if not isinstance(logdir, (str, os.PathLike)):
            raise ArgumentError("logdir", logdir, "must be a path")
        self.logdir = Path(logdir)
        self._tbx = _tensorboardx()  # now: a missing extra stops the run before it starts
        try:
            self.logdir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ArgumentError("logdir", logdir, f"cannot make it: {exc.strerror or exc}") from exc
        self._writer: Any = None
        self._session: Session | None = None
        self._values: np.ndarray | None = None
        self._before = (0, 0.0)  # env steps and seconds at the end of the generation before

    def start_run(self, session: "Session") -> None:
        """Cut the events a resume computes again, and open this session's event file."""
        p = session.progress
        directory = self.logdir / session.run_dir.name
        try:
            directory.mkdir(parents=True, exist_ok=True)
            cut_stale(directory, p.generation, p.env_steps)
            suffix = f".{os.getpid()}.g{p.generation}"
            self._writer = self._tbx.event_file_writer.EventsWriter(
                str(directory / "events"), suffix
            )
        except OSError as exc:
            why = exc.strerror or exc
            raise UsageError(f"{directory}: cannot write TensorBoard events: {why}") from exc
        self._session, self._before = session, (p.env_steps, p.seconds)

    def post_evaluate(self, generation: int, values: np.ndarray) -> None:
        """Keep the generation's values for its histogram."""
        self._values = values

    def scalars(self, row: Row) -> dict[str, float]:
        """The row's columns, the algorithm's own and `steps_per_second`: the finite ones."""
        values: dict[str, object] = dict(zip(COLUMNS, astuple(row), strict=True))
        if self._session is not None:
            values |= self._session.recorded.values
        steps, seconds = self._before
        if row.seconds > seconds:
            values["steps_per_second"] = (row.env_steps - steps) / (row.seconds - seconds)
        return {name: float(v) for name, v in values.items() if _finite(v)}

    def end_generation(self, row: Row) -> None:
        """Write the generation's two events (by generation, by env steps) and fsync them."""
        if self._writer is None:
            return
        summary, pb = self._tbx.summary, self._tbx.proto.event_pb2
        scalars = self.scalars(row)
        by_generation = [
            summary.scalar(f"{GENERATION}/{name}", value).value[0]
            for name, value in scalars.items()
            if name != "generation"
        ]
        values = self._values
        if values is not None and np.isfinite(values).any():
            finite = values[np.isfinite(values)]
            by_generation += summary.histogram(f"{GENERATION}/fitness", finite, "auto").value
        by_steps = [
            summary.scalar(f"{ENV_STEPS}/{name}", value).value[0]
            for name, value in scalars.items()
            if name != "env_steps"
        ]
        for step, items in ((row.generation, by_generation), (row.env_steps, by_steps)):
            summarised = self._tbx.proto.summary_pb2.Summary(value=items)
            self._writer.write_event(pb.Event(wall_time=time.time(), step=step, summary=summarised))
        self._writer.flush()
        self._before, self._values = (row.env_steps, row.seconds), None

    def end_run(self, outcome: "Outcome") -> None:
        """Close the event file."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
