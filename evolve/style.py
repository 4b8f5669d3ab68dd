"""How every evolve figure looks and is written: palette, size, fonts, legend, formats.

Figures are built on matplotlib's Agg canvas, never through pyplot, so importing evolve never
selects a backend and nothing opens a window.
"""

import io
import os
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine

from evolve.core.store import write_out
from evolve.errors import ArgumentError

FORMATS = (".png", ".svg", ".pdf")
"""Output formats `save` writes, by file extension."""


# Okabe & Ito's palette, distinguishable with the common colour-vision deficiencies. Yellow is
# last: it reads poorly on white.
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442")
BEST, MEAN, MEDIAN, HELDOUT, TARGET = "#D55E00", "#0072B2", "#009E73", "#000000", "#555555"
THRESHOLD = ("#999999", "-.")  # the env's reward threshold, where it is not the target

SIZE = (10.0, 5.625)  # inches: 16:9, a slide; 1500 x 844 pixels at the PNG resolution below
PNG_DPI = 150
STYLE: dict[Any, Any] = {
    "font.size": 12,
    "axes.titlesize": 12,
    "axes.labelsize": 13,
    "figure.titlesize": 16,
    "legend.fontsize": 11,
    "xtick.labelsize": 11,
    "ytick.labelsize": 11,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.alpha": 0.3,
}

LEGEND: dict[str, Any] = {
    "loc": "upper left",
    "bbox_to_anchor": (1.02, 1.0),
    "borderaxespad": 0.0,
    "frameon": False,
    "labelspacing": 0.7,
}
"""Legend placement: outside the axes, on the right."""

FIGURE_LEGEND: dict[str, Any] = {
    "loc": "outside right center",
    "frameon": False,
    "labelspacing": 0.7,
}
"""A legend for all the panels of a figure: on the right, outside them."""


def colours(n: int) -> list[Any]:
    """The palette; past its 8 colours, n steps along viridis (also colour-blind safe)."""
    if n <= len(PALETTE):
        return list(PALETTE[:n])
    return [colormaps["viridis"](v) for v in np.linspace(0.0, 0.9, n)]


def new_figure() -> tuple[Figure, Axes]:
    """A slide-sized figure with one axes, constrained layout, on the Agg canvas (no pyplot)."""
    fig = Figure(figsize=SIZE, layout=ConstrainedLayoutEngine(w_pad=0.15, h_pad=0.1))
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def check_out(path: str | os.PathLike[str]) -> Path:
    """The output path, if its extension names a format `save` writes; else an `ArgumentError`."""
    out = Path(path)
    if out.suffix.lower() not in FORMATS:
        suffix = out.suffix or "(none)"
        raise ArgumentError("out", out, f"unknown format {suffix!r} (use {', '.join(FORMATS)})")
    return out


def save(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Write the figure; the format follows the extension (`.png`, `.svg`, `.pdf`)."""
    out = check_out(path)
    suffix = out.suffix.lower()
    buffer = io.BytesIO()
    fig.savefig(buffer, format=suffix[1:], dpi=PNG_DPI, metadata=_metadata(suffix))
    write_out(out, buffer.getvalue())
    return out


def _metadata(suffix: str) -> dict[str, Any]:
    """No creation date, so the same history gives the same file."""
    if suffix == ".svg":
        return {"Date": None}
    if suffix == ".pdf":
        return {"CreationDate": None}
    return {}
