"""How far a run has got through its budget, and when it will end at its recent pace.

A run stops at its generation limit or once its training env steps reach `run.max_env_steps`,
whichever comes first (or earlier, at the target, which no one can foresee: an ETA is the time
to the budget). `Pace` extrapolates the last `WINDOW` generations, so a run whose generations
speed up or slow down (episodes that grow longer as the policy learns) is estimated from what
it does now, not from its average since the start.

>>> pace = Pace(Budget(generations=100, env_steps=0), generation=0, env_steps=0, seconds=0.0)
>>> pace.add(generation=10, env_steps=5_000, seconds=20.0)
>>> pace.done(10, 5_000), format_duration(pace.remaining(10, 5_000))
(' 10/100', '3m00s')
"""

import math
from collections import deque
from dataclasses import dataclass

WINDOW = 10
"""Generations the pace is measured over."""


@dataclass(frozen=True)
class Budget:
    """What ends a run: its generation limit and its env-step budget (0: none)."""

    generations: int
    env_steps: int = 0


def human(n: float) -> str:
    """Short count: 1234567 -> '1.23M'.

    >>> human(950), human(12_345), human(1_234_567)
    ('950', '12.3k', '1.23M')
    """
    for factor, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(n) >= factor:
            return f"{n / factor:.3g}{suffix}"
    return f"{n:.0f}"


def format_duration(seconds: float | None) -> str:
    """A duration as people read one: '7.4s', '3m05s', '2h07m'; '?' when unknown.

    >>> format_duration(7.44), format_duration(185), format_duration(7_650), format_duration(None)
    ('7.4s', '3m05s', '2h07m', '?')
    """
    if seconds is None or not math.isfinite(seconds):
        return "?"
    if seconds < 59.95:
        return f"{max(seconds, 0.0):.1f}s"
    whole = round(seconds)
    if whole < 3600:
        return f"{whole // 60}m{whole % 60:02d}s"
    return f"{whole // 3600}h{whole % 3600 // 60:02d}m"


class Pace:
    """Seconds per generation and per env step over the recent generations, and what follows.

    Args:
        budget: the run's budget.
        generation, env_steps, seconds: where the run starts (a resume: where it resumed).
    """

    def __init__(
        self, budget: Budget, generation: int, env_steps: int, seconds: float, window: int = WINDOW
    ) -> None:
        self.budget = budget
        self._points: deque[tuple[int, int, float]] = deque(maxlen=window + 1)
        self._points.append((generation, env_steps, seconds))

    def add(self, generation: int, env_steps: int, seconds: float) -> None:
        """Record that `generation` generations are done, after so many env steps and seconds."""
        self._points.append((generation, env_steps, seconds))

    def _generations_left(self, generation: int, env_steps: int) -> tuple[float, bool]:
        """Generations to the end of the budget; whether the step budget ends it first."""
        left = float(self.budget.generations - generation)
        if self.budget.env_steps <= 0:
            return left, False
        (g0, s0, _), (g1, s1, _) = self._points[0], self._points[-1]
        if g1 <= g0 or s1 <= s0:
            return left, self.budget.generations > self.budget.env_steps  # >= 1 step a generation
        by_steps = math.ceil(max(self.budget.env_steps - env_steps, 0) / ((s1 - s0) / (g1 - g0)))
        return min(left, by_steps), by_steps < left

    def done(self, generation: int, env_steps: int) -> str:
        """How far through the budget: ' 12/100' generations, or '  8% of 1.5M env steps'.

        The env-step fraction where that budget ends the run first at the recent pace (before
        there is a pace: where the generation limit exceeds it, as every generation takes a step).
        """
        if self._generations_left(generation, env_steps)[1]:
            share = min(env_steps / self.budget.env_steps, 1.0)
            return f"{share:4.0%} of {human(self.budget.env_steps)} env steps"
        total = self.budget.generations
        return f"{generation:>{len(str(total))}}/{total}"

    def remaining(self, generation: int, env_steps: int) -> float | None:
        """Seconds to the end of the budget at the recent pace (None: no pace yet)."""
        (g0, _, t0), (g1, _, t1) = self._points[0], self._points[-1]
        if g1 <= g0:
            return None
        left, _ = self._generations_left(generation, env_steps)
        return left * (t1 - t0) / (g1 - g0)


def runs_eta(done: int, total: int, elapsed: float) -> float | None:
    """Seconds left for `total` runs of like budgets, `done` of them in `elapsed` seconds.

    >>> runs_eta(3, 12, 60.0), runs_eta(0, 12, 60.0)
    (180.0, None)
    """
    return None if done == 0 else elapsed * (total - done) / done
