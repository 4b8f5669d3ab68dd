"""The reporters that come with evolve: a function of the row as a reporter, the progress line.

A reporter (`evolve.core.session.Reporter`, where the session's events are declared) has events
with no-op defaults, as in neat-python's `reporting.py`; like an SB3 callback, `end_generation`
stops the run by returning False (the session then writes a checkpoint, and the outcome's reason
is `STOPPED`). A plain function of the row is a reporter too (`as_reporter`). `ProgressLine` is
the progress line of a run, `RunsLine` that of a comparison.

>>> from evolve.core.reporters import as_reporter
>>> stop_at_400 = as_reporter(lambda row: row.best < 400)  # False once best >= 400: stop
"""

import sys
import time
from collections.abc import Callable, Sequence
from typing import TextIO

from evolve.core.eta import Budget, Pace, format_duration, human, runs_eta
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


class ProgressLine(Reporter):
    """One line per generation: how far through the budget, best, mean, env steps, steps/s, time.

    `gen 12/100` counts the generations done against the generation limit; where the env-step
    budget ends the run first, the line shows the share of it instead (`8% of 1.5M env steps`).
    Elapsed time is the run's (a resume's earlier sessions included); the ETA is the time to the
    budget at the pace of the recent generations (`eta.Pace`), so a run that stops at its target
    ends sooner. Without `start_run` (no session) the line has no total and no ETA.

    With `in_place` (by default: whether the stream is a terminal), a generation that takes
    longer than `live_after` seconds also shows how far its evaluation has got (chunks done, env
    steps and steps/s so far), rewritten in place until the generation's own line replaces it;
    a log or a pipe gets the generations' lines alone.
    """

    def __init__(
        self, stream: TextIO = sys.stderr, live_after: float = 2.0, in_place: bool | None = None
    ) -> None:
        self.stream = stream
        self.live_after = live_after
        self.in_place = stream.isatty() if in_place is None else in_place
        self._steps = 0
        self._clock = time.perf_counter()
        self._live = False  # a partial line is on screen
        self._pace: Pace | None = None

    def start_run(self, session: Session) -> None:
        """Count steps per second and the pace from where the session starts (a resume's own)."""
        p, run = session.progress, session.config.run
        self._steps, self._clock = p.env_steps, time.perf_counter()
        budget = Budget(run.generations, run.max_env_steps)
        self._pace = Pace(budget, p.generation, p.env_steps, p.seconds)

    def evaluation_progress(self, generation: int, done: int, chunks: int, env_steps: int) -> None:
        """Rewrite the live line, once the generation has run for `live_after` seconds."""
        elapsed = time.perf_counter() - self._clock
        if not self.in_place or elapsed < self.live_after:
            return
        self.stream.write(
            f"\rgen {generation + 1:>4}  evaluating: {done}/{chunks} chunks, "
            f"{human(env_steps)} env steps, {human(env_steps / elapsed)} steps/s\x1b[K"
        )
        self.stream.flush()
        self._live = True

    def end_generation(self, row: Row) -> None:
        """One line for the generation just recorded (over the live line, if there is one)."""
        now = time.perf_counter()
        rate = (row.env_steps - self._steps) / max(now - self._clock, 1e-9)
        self._steps, self._clock = row.env_steps, now
        done, eta = f"{row.generation + 1:>4}", ""
        if self._pace is not None:
            self._pace.add(row.generation + 1, row.env_steps, row.seconds)
            done = self._pace.done(row.generation + 1, row.env_steps)
            eta = (
                f"  ETA {format_duration(self._pace.remaining(row.generation + 1, row.env_steps))}"
            )
        held = "" if row.eval_return is None else f"  held-out {row.eval_return:8.2f}"
        start = "\r" if self._live else ""
        self._live = False
        end = "\x1b[K\n" if self.in_place else "\n"
        self.stream.write(
            f"{start}gen {done}  best {row.best:8.2f}  mean {row.mean:8.2f}  "
            f"env steps {human(row.env_steps):>6}  {human(rate):>6} steps/s  "
            f"{format_duration(row.seconds):>6}{eta}{held}{end}"
        )
        self.stream.flush()


class RunsLine:
    """The progress of a comparison on stderr: runs done of the total, elapsed time and an ETA.

    One line as the comparison starts and one as each run ends; the ETA assumes the runs left
    take as long as those done (they have the same budget).
    """

    def __init__(self, total: int, at_a_time: int, stream: TextIO = sys.stderr) -> None:
        self.total, self.stream = total, stream
        self._done, self._clock = 0, time.perf_counter()
        self._say(f"0/{total} runs done, {min(at_a_time, total)} at a time")

    def run_done(self, name: str) -> None:
        """Say that run `name` has ended."""
        self._done += 1
        elapsed = time.perf_counter() - self._clock
        left = format_duration(runs_eta(self._done, self.total, elapsed))
        self._say(
            f"{self._done}/{self.total} runs done ({name}), elapsed {format_duration(elapsed)}, "
            f"ETA {left}"
        )

    def _say(self, text: str) -> None:
        self.stream.write(f"compare: {text}\n")
        self.stream.flush()
