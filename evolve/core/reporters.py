"""The reporters that come with evolve: a function of the row as a reporter, the progress line.

A reporter (`evolve.core.session.Reporter`, where the session's events are declared) has events
with no-op defaults, as in neat-python's `reporting.py`; like an SB3 callback, `end_generation`
stops the run by returning False (the session then writes a checkpoint, and the outcome's reason
is `STOPPED`). A plain function of the row is a reporter too (`as_reporter`). `ProgressLine` is
the terminal's progress line.

>>> from evolve.core.reporters import as_reporter
>>> stop_at_400 = as_reporter(lambda row: row.best < 400)  # False once best >= 400: stop
"""

import sys
import time
from collections.abc import Callable, Sequence
from typing import TextIO

from evolve.core.history import Row
from evolve.core.session import Reporter, Session
from evolve.errors import ArgumentError


class Callback(Reporter):
    """A function of each generation's row as a reporter; it stops the run by returning False."""

    def __init__(self, function: Callable[[Row], bool | None]) -> None:
        self.function = function

    def end_generation(self, row: Row) -> bool | None:
        """The function's verdict on the row."""
        return self.function(row)


def as_reporter(reporter: "Reporter | Callable[[Row], bool | None]") -> Reporter:
    """A reporter as it is, or a function of the row wrapped in a `Callback`."""
    if isinstance(reporter, Reporter):
        return reporter
    if callable(reporter):
        return Callback(reporter)
    raise TypeError(f"a reporter is a Reporter or a function of the row, not {reporter!r}")


def as_reporters(reporters: object) -> list[Reporter]:
    """The `reporters=` argument of a run: a sequence of reporters, each as `as_reporter` makes it.

    Raises:
        ArgumentError: not a sequence (one reporter alone, say), or an item that is no reporter.
    """
    if isinstance(reporters, (Reporter, str, bytes)) or not isinstance(reporters, Sequence):
        raise ArgumentError(
            "reporters",
            reporters,
            "must be a sequence of reporters (evolve.Reporter, or functions of the row): "
            "put one in a list",
        )
    for reporter in reporters:
        if not (isinstance(reporter, Reporter) or callable(reporter)):
            raise ArgumentError(
                "reporters", reporters, f"{reporter!r} is neither a Reporter nor a function"
            )
    return [as_reporter(reporter) for reporter in reporters]


def human(n: float) -> str:
    """Short count: 1234567 -> '1.23M'.

    >>> human(950), human(12_345), human(1_234_567)
    ('950', '12.3k', '1.23M')
    """
    for factor, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(n) >= factor:
            return f"{n / factor:.3g}{suffix}"
    return f"{n:.0f}"


class ProgressLine(Reporter):
    """Prints generation, best, mean, env steps, steps/s and elapsed time after each generation.

    A generation that takes longer than `live_after` seconds also shows how far its evaluation
    has got (chunks done, env steps and steps/s so far), rewritten in place on the same line
    until the generation's own line replaces it.
    """

    def __init__(self, stream: TextIO = sys.stderr, live_after: float = 2.0) -> None:
        self.stream = stream
        self.live_after = live_after
        self._steps = 0
        self._clock = time.perf_counter()
        self._live = False  # a partial line is on screen

    def start_run(self, session: Session) -> None:
        """Count steps per second from where the session starts (a resume's own steps)."""
        self._steps, self._clock = session.progress.env_steps, time.perf_counter()

    def evaluation_progress(self, generation: int, done: int, chunks: int, env_steps: int) -> None:
        """Rewrite the live line, once the generation has run for `live_after` seconds."""
        elapsed = time.perf_counter() - self._clock
        if elapsed < self.live_after:
            return
        self.stream.write(
            f"\rgen {generation:4d}  evaluating: {done}/{chunks} chunks, "
            f"{human(env_steps)} env steps, {human(env_steps / elapsed)} steps/s\x1b[K"
        )
        self.stream.flush()
        self._live = True

    def end_generation(self, row: Row) -> None:
        """One line for the generation just recorded (over the live line, if there is one)."""
        now = time.perf_counter()
        rate = (row.env_steps - self._steps) / max(now - self._clock, 1e-9)
        self._steps, self._clock = row.env_steps, now
        held = "" if row.eval_return is None else f"  held-out {row.eval_return:8.2f}"
        start = "\r" if self._live else ""
        self._live = False
        self.stream.write(
            f"{start}gen {row.generation:4d}  best {row.best:8.2f}  mean {row.mean:8.2f}  "
            f"env steps {human(row.env_steps):>6}  {human(rate):>6} steps/s  "
            f"{row.seconds:7.1f}s{held}\x1b[K\n"
        )
        self.stream.flush()
