"""The run's log: a file in the run directory that also receives the workers' records.

Worker processes are forked after the handlers are wrapped by multiprocessing-logging, so their
records travel through a queue to the main process, which writes them to `run.log`. Warnings also go
to stderr as one line each. `run.log` is opened by `safe_files`: a symlink, FIFO or directory in its
place is refused (exit 2 naming it), never written through.
"""

import io
import logging
import multiprocessing
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import multiprocessing_logging

from evolve import safe_files
from evolve.core.rundir import LOG_FILE

_WAKE = "evolve: the run log closes"  # the message of the record that wakes a receiver


class _Sink(logging.Handler):
    """The handler behind a receiver: writes records with `inner`, drops the wake-up record."""

    def __init__(self, inner: logging.Handler) -> None:
        super().__init__(inner.level)
        self.inner = inner
        self.filters = inner.filters
        self.formatter = inner.formatter

    def setFormatter(self, fmt: logging.Formatter | None) -> None:  # noqa: N802 (logging's name)
        """Format with `fmt` (the receiver passes its formatter on)."""
        super().setFormatter(fmt)
        self.inner.setFormatter(fmt)

    def emit(self, record: logging.LogRecord) -> None:
        """Write the record with the inner handler (not the wake-up record)."""
        if record.msg != _WAKE:
            self.inner.emit(record)

    def close(self) -> None:
        """Close the inner handler too."""
        self.inner.close()
        super().close()


class _Receiver(multiprocessing_logging.MultiProcessingHandler):
    """multiprocessing-logging's handler, closing at once rather than at its next 0.2 s poll.

    Its receiving thread polls the queue with a 0.2 s timeout and its `close` waits for the poll
    to end, which cost every command that ran workers up to 0.2 s per handler. This `close` does
    what the library's does (0.4: mark closed, join the thread, close the sub-handler), with a
    wake-up record sent between marking and joining, so the poll ends at once.
    """

    _is_closed: bool

    def close(self) -> None:
        """Mark closed, wake the receiving thread, wait for it to drain the queue, close."""
        if self._is_closed:
            return
        self._is_closed = True
        self.queue.put_nowait(logging.makeLogRecord({"msg": _WAKE}))
        self._receive_thread.join(5.0)
        self.sub_handler.close()
        logging.Handler.close(self)


class _RunLogHandler(logging.FileHandler):
    """A `FileHandler` whose file is opened by `safe_files.open_append` (a regular file only)."""

    def __init__(self, path: Path) -> None:
        self.path = path  # as given (FileHandler keeps it absolute), for the error messages
        super().__init__(path)

    def _open(self) -> io.TextIOWrapper:
        return safe_files.open_append(self.path)


class _OneLine(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        return f"{record.levelname.lower()}: {record.getMessage()}"


@contextmanager
def run_log(run_dir: Path) -> Iterator[logging.Logger]:
    """Log `evolve.*` records (workers' included) to `run_dir/run.log` while the block runs."""
    logger = logging.getLogger("evolve")
    logger.setLevel(logging.DEBUG)
    logger.propagate = False
    file_handler = _RunLogHandler(run_dir / LOG_FILE)
    file_handler.setLevel(logging.DEBUG)
    file_handler.setFormatter(
        logging.Formatter("%(asctime)s %(processName)s %(name)s %(levelname)s %(message)s")
    )
    stderr_handler = logging.StreamHandler(sys.stderr)
    stderr_handler.setLevel(logging.WARNING)
    stderr_handler.setFormatter(_OneLine())
    stderr_handler.addFilter(lambda record: record.levelno == logging.WARNING)
    if multiprocessing.get_start_method(allow_none=True) != "fork":
        multiprocessing.set_start_method("fork", force=True)
    receivers = [
        _Receiver(f"mp-handler-{name}", _Sink(handler))
        for name, handler in (("file", file_handler), ("stderr", stderr_handler))
    ]
    for receiver in receivers:
        logger.addHandler(receiver)
    try:
        yield logger
    finally:
        for receiver in receivers:
            logger.removeHandler(receiver)
            receiver.close()
