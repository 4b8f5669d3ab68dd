"""Small multiples: a figure too crowded for one axes becomes panels on shared axes.

More than `CROWDED` curves on one axes cannot be told apart. Comparisons of algorithms then get
one panel per algorithm family (the families below; an algorithm of your own is a family of its
own), overlays of runs one panel per run; every panel has the same x and y limits, so a curve
reads against the others at a glance.
"""

from collections.abc import Sequence
from typing import Literal

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine

from evolve.style import SIZE

CROWDED = 4
"""The most curves one axes shows; past it, panels."""

FAMILIES = {
    "ga": "GA · NEAT · random",
    "neat": "GA · NEAT · random",
    "random": "GA · NEAT · random",
    "openai-es": "evolution strategies",
    "pgpe": "evolution strategies",
    "ars": "evolution strategies",
    "cma-es": "evolution strategies",
    "reinforce": "policy gradients",
    "ppo": "policy gradients",
}
"""Algorithm -> family: selection over a population; evolution strategies (a search
distribution's mean, and CMA-ES's covariance, moved by its samples' returns); gradients of the
policy's own log-likelihood. At most `CROWDED` built-ins each."""


def by_family(algorithms: Sequence[str]) -> dict[str, list[str]]:
    """The algorithms grouped by family, families and members in order of first appearance.

    >>> by_family(["ga", "reinforce", "neat", "mine"])
    {'GA · NEAT · random': ['ga', 'neat'], 'policy gradients': ['reinforce'], 'mine': ['mine']}
    """
    families: dict[str, list[str]] = {}
    for name in dict.fromkeys(algorithms):
        families.setdefault(FAMILIES.get(name, name), []).append(name)
    return families


def grid(
    rows: int, columns: int, sharex: bool | Literal["row"], used: int | None = None
) -> list[list[Axes]]:
    """A slide-wide figure of `rows` x `columns` axes on one y axis; its axes, row by row.

    `sharex` as matplotlib's (True, False, "row", "col"). With `used`, the axes past the first
    `used` are hidden. More than one row makes the figure taller than a slide.
    """
    height = SIZE[1] * (1.0 if rows == 1 else 1.3)
    fig = Figure(figsize=(SIZE[0], height), layout=ConstrainedLayoutEngine(w_pad=0.1, h_pad=0.1))
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, columns, sharey=True, sharex=sharex, squeeze=False)
    for k in range(rows * columns if used is None else used, rows * columns):
        axes.flat[k].set_visible(False)
        axes.flat[k - columns].xaxis.set_tick_params(labelbottom=True)  # the one above is last
    return [list(row) for row in axes]
