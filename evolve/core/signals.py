"""Prompt stop on the first Ctrl-C or SIGTERM, immediate exit on the second.

The first signal stops the run now: the generation in flight is abandoned (its evaluation, the
only long part of a generation, is interrupted by `GenerationAbandoned`), the session writes the
checkpoint of the last completed generation, stops its workers and exits 130 (SIGINT) or 143
(SIGTERM). A second signal runs the registered emergency callbacks (which kill the workers) and
exits at once with the same code.
"""

import os
import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any


class GenerationAbandoned(BaseException):
    """Raised into an evaluation by the first stop signal (a BaseException, as Ctrl-C is)."""


class GracefulStop:
    """Records the first stop signal and abandons the evaluation in flight; the second exits."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._emergency: list[Callable[[], None]] = []
        self._previous: dict[int, Any] = {}
        self._abandonable = False

    @property
    def requested(self) -> bool:
        """Whether a stop signal has arrived."""
        return self.signum is not None

    @property
    def exit_code(self) -> int:
        """128 + the signal number: 130 for SIGINT, 143 for SIGTERM."""
        if self.signum is None:
            raise RuntimeError("no stop signal has arrived")
        return 128 + self.signum

    def on_emergency(self, callback: Callable[[], None]) -> None:
        """Run `callback` before exiting on a second signal."""
        self._emergency.append(callback)

    @contextmanager
    def abandonable(self) -> Iterator[None]:
        """A block that a stop signal ends at once with `GenerationAbandoned` (an evaluation).

        Everything outside such blocks (history rows, checkpoints, the champion file) runs to
        its end, so a signal never leaves a half-written file.
        """
        if self.requested:
            raise GenerationAbandoned
        self._abandonable = True
        try:
            yield
        finally:
            self._abandonable = False

    def __enter__(self) -> "GracefulStop":
        """Handle SIGINT and SIGTERM in this (the main) process until the block ends."""
        self._previous = {
            s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)
        }
        return self

    def __exit__(self, *exc: object) -> None:
        """Restore the previous handlers, unless a stop was requested.

        After a graceful stop the command is ending: a signal during its last steps (the final
        line, the interpreter's exit) still ends it at once with the same exit code.
        """
        if self.requested:
            return
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is None:
            self.signum = signum
            name = signal.Signals(signum).name
            os.write(
                2,
                f"evolve: {name}: stopping, after a checkpoint of the last completed generation "
                "(again to stop at once)\n".encode(),
            )
            if self._abandonable:
                self._abandonable = False  # raised once
                raise GenerationAbandoned
            return
        for callback in self._emergency:
            callback()
        os._exit(128 + self.signum)
