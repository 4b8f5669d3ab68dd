"""One curve from several seeds' curves, without drawing more than the seeds show.

At each x the figure shows the median of the seeds and a band from the lowest seed to the
highest: every point of the band is a value some seed reached, so it never leaves the range of
returns the env can give (a +-1 std band does, above 500 on CartPole), and its lower edge is the
worst seed, which the tables report too. Quartiles of 3 to 10 seeds would be interpolations
between two of them.

Every point is over the same seeds. A seed's curve is a step function: its latest value at or
before x. The curve starts once every seed has a first value. A seed that stopped because it
reached its target is held at its last value to the right (reaching the target is what it was
run for), and where it stopped is returned as a point to mark; a seed that stopped otherwise
(its budget spent, a run still going) ends the curve there, so no point is ever over fewer seeds.
"""

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Patch


@dataclass(frozen=True)
class SeedCurve:
    """One seed's values at increasing x, and whether it stopped by reaching its target."""

    xs: np.ndarray
    ys: np.ndarray
    solved: bool


@dataclass(frozen=True)
class SeedBand:
    """Median and min-max across seeds, as steps at `xs` (each value holds until the next x).

    Attributes:
        xs: every x at which some seed's value changes, from where all seeds have a value to
            where the curve ends.
        low, median, high: the lowest, median and highest seed at each x (NaN where no seed
            has a number, e.g. a generation in which every individual failed).
        stops: `(x, y)` of each seed that reached its target and stopped before the curve's end.
        cut: the curve ends before the longest seed does, where a seed that had not reached
            its target stopped.
    """

    xs: np.ndarray
    low: np.ndarray
    median: np.ndarray
    high: np.ndarray
    stops: list[tuple[float, float]]
    cut: bool


def held(xs: np.ndarray, ys: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """The latest of `ys` at or before each grid point; NaN before the first.

    >>> held(np.array([1.0, 3.0]), np.array([10.0, 30.0]), np.array([0.0, 1.0, 2.0, 5.0]))
    array([nan, 10., 10., 30.])
    """
    if not xs.size:
        return np.full(grid.shape, np.nan)
    index = np.searchsorted(xs, grid, side="right") - 1
    return np.where(index >= 0, ys[np.maximum(index, 0)], np.nan)


def _quantiles(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Min, median and max over axis 0 of each column's numbers: NaN (and no warning) for none."""
    empty = np.isnan(values).all(axis=0)
    filled = np.where(empty, 0.0, values)  # numpy warns of a column of NaN alone
    low, median, high = np.nanmin(filled, 0), np.nanmedian(filled, 0), np.nanmax(filled, 0)
    return tuple(np.where(empty, np.nan, v) for v in (low, median, high))  # type: ignore[return-value]


def band(curves: Sequence[SeedCurve], end: float) -> SeedBand | None:
    """The seeds' median and min-max up to `end` (the right edge); None if a seed has no value."""
    if not curves or any(not c.xs.size for c in curves):
        return None
    start = max(float(c.xs[0]) for c in curves)
    unsolved = [float(c.xs[-1]) for c in curves if not c.solved]
    stop = min(unsolved, default=end)
    stop = max(stop, start)
    steps = np.concatenate([c.xs for c in curves] + [np.array([start, stop])])
    xs = np.unique(steps[(steps >= start) & (steps <= stop)])
    low, median, high = _quantiles(np.stack([held(c.xs, c.ys, xs) for c in curves]))
    stops = [(float(c.xs[-1]), float(c.ys[-1])) for c in curves if c.solved and c.xs[-1] < stop]
    cut = stop < max(float(c.xs[-1]) for c in curves)
    return SeedBand(xs, low, median, high, stops, cut)


def draw(
    ax: Axes, drawn: SeedBand, colour: Any, gid: str, line: str = "median", steps: bool = True
) -> None:
    """The band, the median (gids `GID:band`, `GID:LINE`) and marks (`GID:stops`, `GID:cut`).

    `steps`: draw each value until the next x (env steps, seconds); else join the points.
    """
    drawstyle = "steps-post" if steps else "default"
    step: Literal["post"] | None = "post" if steps else None
    ax.fill_between(
        drawn.xs,
        drawn.low,
        drawn.high,
        step=step,
        color=colour,
        alpha=0.2,
        linewidth=0,
        gid=f"{gid}:band",
    )
    ax.plot(
        drawn.xs,
        drawn.median,
        color=colour,
        linewidth=2.2,
        drawstyle=drawstyle,
        gid=f"{gid}:{line}",
    )
    if drawn.stops:
        stops = np.array(drawn.stops)
        ax.scatter(
            stops[:, 0],
            stops[:, 1],
            s=26,
            facecolors="white",
            edgecolors=colour,
            zorder=4,
            gid=f"{gid}:stops",
        )
    if drawn.cut:
        ax.plot(
            drawn.xs[-1],
            drawn.median[-1],
            marker="|",
            markersize=12,
            color=colour,
            gid=f"{gid}:cut",
        )


def draw_context(ax: Axes, drawn: SeedBand, steps: bool = True) -> None:
    """Another panel's median, thin and grey, behind this panel's curves."""
    ax.plot(
        drawn.xs,
        drawn.median,
        color="#bbbbbb",
        linewidth=1,
        drawstyle="steps-post" if steps else "default",
    )


def legend(bands: Sequence[SeedBand]) -> tuple[list[Any], list[str]]:
    """Legend entries for the band and for the marks the bands drew."""
    handles: list[Any] = [Patch(color="grey", alpha=0.3)]
    labels = ["lowest to highest seed"]
    if any(b.stops for b in bands):
        handles.append(
            Line2D([], [], marker="o", markerfacecolor="white", markeredgecolor="black", ls="")
        )
        labels.append("a seed reached its target\nand stopped (held after)")
    if any(b.cut for b in bands):
        handles.append(Line2D([], [], marker="|", markersize=12, color="black", linestyle=""))
        labels.append("a seed stopped short of\nits target (curve ends)")
    return handles, labels
