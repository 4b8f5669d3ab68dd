"""Figures from run directories: fitness per generation, overlays of runs, and seed aggregates.

A run's figure shows, per generation, the best fitness, the population mean with a +-1 std band
and the median, the champion's held-out returns where they were measured, and the target. Several
runs overlay their best (solid) and mean (dashed) curves, one colour per run, with a legend naming
env, algorithm and seed. With `aggregate=True`, runs whose configurations differ only in the seed
are drawn as one curve: the mean across seeds with a +-1 std band, over the range every run covers.

Only text is read: `history.csv` through the csv module (a last line still being written is left
out, so a run in progress plots what it has so far) and `config.toml` through
`evolve.config.load_file`. Nothing is unpickled. Figures are built on matplotlib's Agg canvas,
without pyplot, so they never need a display:

>>> from evolve.viz.plotting import figure, save  # doctest: +SKIP
>>> fig = figure(["populations/run-a", "populations/run-b"], x="env_steps")  # doctest: +SKIP
>>> save(fig, "plots/a-vs-b.svg")  # doctest: +SKIP
"""

import dataclasses
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from functools import reduce
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import EngFormatter, MaxNLocator

from evolve import config, envs
from evolve.config import Config
from evolve.core import history, rundir
from evolve.core.history import X_AXES
from evolve.core.results import Run
from evolve.errors import UsageError
from evolve.viz.style import (
    BEST,
    HELDOUT,
    LEGEND,
    MEAN,
    MEDIAN,
    STYLE,
    TARGET,
    THRESHOLD,
    colours,
    new_figure,
)

# Settings that never change results (workers and backend may change, results must not:
# docs/determinism.md).
NEUTRAL = {"run.seed", "evaluation.workers", "evaluation.backend", "evaluation.chunks_per_worker"}


@dataclass(frozen=True)
class RunHistory:
    """A run's configuration and the history rows written so far.

    Attributes:
        name: the run directory's name.
        path: the run directory.
        config: the run's configuration, from its `config.toml`.
        columns: every history column as a float64 array, one value per generation (NaN where a
            cell is empty, e.g. `eval_return` on generations without a held-out evaluation).

    """

    name: str
    path: Path
    config: Config
    columns: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.columns["generation"])

    @property
    def env_id(self) -> str:
        """The env the run evolved on."""
        return self.config.env.id

    @property
    def algorithm(self) -> str:
        """The run's algorithm."""
        return self.config.run.algorithm

    @property
    def seed(self) -> int:
        """The run seed."""
        return self.config.run.seed


def read_run(path: str | os.PathLike[str]) -> RunHistory:
    """Read a run directory's `config.toml` and `history.csv`; `UsageError` names what is wrong."""
    run_dir = rundir.find(Path(path).parent, Path(path).name)
    cfg = config.load_file(run_dir / rundir.CONFIG_FILE)
    return RunHistory(
        run_dir.name, run_dir, cfg, history.read_columns(run_dir / rundir.HISTORY_FILE)
    )


def _history(run: "str | os.PathLike[str] | RunHistory | Run") -> RunHistory:
    if isinstance(run, RunHistory):
        return run
    return read_run(run.path if isinstance(run, Run) else run)


def _flat(cfg: Config) -> dict[str, Any]:
    sections = {name: getattr(cfg, name) for name in ("run", "env", "policy", "evaluation")}
    sections[cfg.run.algorithm] = cfg.algorithm
    flat = {}
    for name, section in sections.items():
        for key, value in dataclasses.asdict(section).items():
            flat[f"{name}.{key}"] = repr(value)
    return flat


def _differences(runs: Sequence[RunHistory]) -> list[str]:
    """For each run, the settings (seed and result-neutral ones aside) in which the runs differ."""
    flats = [_flat(run.config) for run in runs]
    keys = sorted({k for flat in flats for k in flat} - NEUTRAL)
    varying = [k for k in keys if len({flat.get(k) for flat in flats}) > 1]
    varying = [k for k in varying if k not in ("env.id", "run.algorithm")]
    return [
        ", ".join(f"{k.split('.', 1)[1]}={flat[k]}" for k in varying[:2] if k in flat)
        for flat in flats
    ]


def _labels(runs: Sequence[RunHistory]) -> list[str]:
    """Legend labels naming env, algorithm and seed; made unique with settings, then names."""
    labels = [f"{run.env_id} · {run.algorithm} · seed {run.seed}" for run in runs]
    if len(set(labels)) < len(labels):
        labels = [
            f"{label}\n{extra}" if extra else label
            for label, extra in zip(labels, _differences(runs), strict=True)
        ]
    if len(set(labels)) < len(labels):
        labels = [f"{label} ({run.name})" for label, run in zip(labels, runs, strict=True)]
    return labels


def _threshold(env_id: str) -> float | None:
    """The env's registered reward threshold, when gymnasium knows the id (no module imported)."""
    try:
        threshold = gym.spec(envs.registry_id(env_id)).reward_threshold
    except gym.error.Error:
        return None
    return None if threshold is None else float(threshold)


def _reference_lines(ax: Axes, runs: Sequence[RunHistory]) -> list[Line2D]:
    """Horizontal lines at the runs' finite targets and their envs' reward thresholds."""
    lines: dict[float, tuple[str, str]] = {}  # value -> (label, gid)
    for run in runs:
        threshold = _threshold(run.env_id)
        target = run.config.run.target
        if target is not None and math.isfinite(target):
            same = threshold is not None and threshold == target
            label = f"target {target:g}" + (" (reward threshold)" if same else "")
            lines.setdefault(target, (label, "target"))
        if threshold is not None:
            lines.setdefault(threshold, (f"reward threshold {threshold:g}", "threshold"))
    drawn = []
    for value, (label, gid) in sorted(lines.items(), reverse=True):
        colour, dashes = (TARGET, ":") if gid == "target" else THRESHOLD
        line = ax.axhline(value, color=colour, linestyle=dashes, linewidth=1.5, label=label)
        line.set_gid(gid)
        drawn.append(line)
    return drawn


def _marker(n: int) -> str:
    return "o" if n <= 15 else ""


def _single(ax: Axes, run: RunHistory, x: str) -> None:
    c = run.columns
    xs, mean, std = c[x], c["mean"], c["std"]
    marker = _marker(len(run))
    band = ax.fill_between(
        xs, mean - std, mean + std, color=MEAN, alpha=0.18, linewidth=0, gid=f"{run.name}:band"
    )
    (mean_line,) = ax.plot(
        xs, mean, color=MEAN, linewidth=2, marker=marker, markersize=4, gid=f"{run.name}:mean"
    )
    (best_line,) = ax.plot(
        xs,
        c["best"],
        color=BEST,
        linewidth=2.2,
        marker=marker,
        markersize=4,
        gid=f"{run.name}:best",
    )
    # Drawn over the best line: once most of the population is as good, the two coincide.
    (median_line,) = ax.plot(
        xs,
        c["median"],
        color=MEDIAN,
        linewidth=1.6,
        linestyle="--",
        marker="x" if len(run) == 1 else "",
        gid=f"{run.name}:median",
    )
    if len(run) == 1:  # a band of one point has no width: show the std as a bar
        ax.vlines(xs, mean - std, mean + std, color=MEAN, alpha=0.3, linewidth=10)
    handles: list[Any] = [best_line, (band, mean_line), median_line]
    labels = ["best fitness", "population mean ± 1 std", "population median"]
    measured = ~np.isnan(c["eval_return"])
    if measured.any():
        points = ax.scatter(
            xs[measured],
            c["eval_return"][measured],
            color=HELDOUT,
            marker="D",
            s=36,
            zorder=5,
            gid=f"{run.name}:eval_return",
        )
        handles.append(points)
        labels.append(
            f"champion's held-out return\n({run.config.run.eval_episodes} fresh episodes)"
        )
    for line in _reference_lines(ax, [run]):
        handles.append(line)
        labels.append(str(line.get_label()))
    ax.legend(handles, labels, **LEGEND)


def _overlay(ax: Axes, runs: Sequence[RunHistory], x: str) -> None:
    handles: list[Any] = []
    labels = _labels(runs)
    any_heldout = False
    for run, colour in zip(runs, colours(len(runs)), strict=True):
        c = run.columns
        marker = _marker(len(run))
        (best,) = ax.plot(
            c[x],
            c["best"],
            color=colour,
            linewidth=2.2,
            marker=marker,
            markersize=4,
            gid=f"{run.name}:best",
        )
        ax.plot(
            c[x], c["mean"], color=colour, linewidth=1.3, linestyle="--", gid=f"{run.name}:mean"
        )
        measured = ~np.isnan(c["eval_return"])
        if measured.any():
            any_heldout = True
            ax.scatter(
                c[x][measured],
                c["eval_return"][measured],
                color=colour,
                edgecolors="black",
                linewidths=0.6,
                marker="D",
                s=36,
                zorder=5,
                gid=f"{run.name}:eval_return",
            )
        handles.append(best)
    handles.append(Patch(visible=False))
    labels.append("")
    handles.append(Line2D([], [], color="black", linewidth=2.2))
    labels.append("best fitness")
    handles.append(Line2D([], [], color="black", linewidth=1.3, linestyle="--"))
    labels.append("population mean")
    if any_heldout:
        handles.append(
            Line2D([], [], color="grey", marker="D", markeredgecolor="black", linestyle="")
        )
        labels.append("champion's held-out return")
    for line in _reference_lines(ax, runs):
        handles.append(line)
        labels.append(str(line.get_label()))
    ax.legend(handles, labels, **LEGEND)


def _groups(runs: Sequence[RunHistory]) -> list[list[RunHistory]]:
    """Runs grouped by configuration, the seed (and result-neutral settings) aside."""
    groups: dict[tuple[tuple[str, Any], ...], list[RunHistory]] = {}
    for run in runs:
        key = tuple(sorted((k, v) for k, v in _flat(run.config).items() if k not in NEUTRAL))
        groups.setdefault(key, []).append(run)
    return list(groups.values())


def mean_std(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std over axis 0 of the numbers of each column: NaN (and no warning) for none.

    >>> mean, std = mean_std(np.array([[1.0, np.nan], [3.0, np.nan]]))
    >>> mean.tolist(), std.tolist()
    ([2.0, nan], [1.0, nan])
    """
    empty = np.isnan(values).all(axis=0)
    filled = np.where(empty, 0.0, values)  # numpy warns of a column of NaN alone
    with np.errstate(invalid="ignore", over="ignore"):
        mean, std = np.nanmean(filled, axis=0), np.nanstd(filled, axis=0)
    return np.where(empty, np.nan, mean), np.where(empty, np.nan, std)


def _seeds(seeds: Sequence[int]) -> str:
    """`0-4` for a consecutive range, else `0, 2, 7`.

    >>> _seeds([2, 0, 1]), _seeds([0, 2, 7]), _seeds([3])
    ('seeds 0-2', 'seeds 0, 2, 7', 'seed 3')
    """
    ordered = sorted(seeds)
    if len(ordered) == 1:
        return f"seed {ordered[0]}"
    if len(ordered) > 2 and ordered == list(range(ordered[0], ordered[-1] + 1)):
        return f"seeds {ordered[0]}-{ordered[-1]}"
    return "seeds " + ", ".join(map(str, ordered))


def align(group: Sequence[RunHistory], x: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The group's curves on one x grid, over the range every run covers.

    Returns:
        xs: the common x values: the generations every run has, or for `env_steps` and `seconds`
            (which differ between runs) 200 points spanning the range every run covers; a single
            run keeps its own x values.
        values: `best` and `mean` as `(runs, len(xs))` arrays (linearly interpolated on xs).

    """
    if x == "generation" or len(group) == 1:
        gens = reduce(np.intersect1d, [run.columns["generation"] for run in group])
        rows = [np.isin(run.columns["generation"], gens) for run in group]
        xs = group[0].columns[x][rows[0]]
        values = {
            name: np.stack([run.columns[name][r] for run, r in zip(group, rows, strict=True)])
            for name in ("best", "mean")
        }
        return xs, values
    low = max(float(run.columns[x][0]) for run in group)
    high = min(float(run.columns[x][-1]) for run in group)
    if not high > low:
        names = ", ".join(run.name for run in group)
        raise UsageError(f"runs {names} share no range of {x} to aggregate over")
    xs = np.linspace(low, high, 200)
    values = {
        name: np.stack([np.interp(xs, run.columns[x], run.columns[name]) for run in group])
        for name in ("best", "mean")
    }
    return xs, values


def _aggregate(ax: Axes, runs: Sequence[RunHistory], x: str) -> str:
    """Draw one mean-across-seeds curve per group; returns a note on truncated ranges ('' if none)."""
    groups = _groups(runs)
    heads = [group[0] for group in groups]
    base = [f"{run.env_id} · {run.algorithm}" for run in heads]
    extras = _differences(heads) if len(set(base)) < len(base) else [""] * len(heads)
    handles: list[Any] = []
    labels: list[str] = []
    truncated = False
    xs = np.zeros(0)
    for k, (group, colour) in enumerate(zip(groups, colours(len(groups)), strict=True)):
        xs, values = align(group, x)
        truncated |= any(run.columns[x][-1] > xs[-1] for run in group)
        (best_mean, best_std), (mean_mean, _) = mean_std(values["best"]), mean_std(values["mean"])
        tag = f"group{k}"
        band = ax.fill_between(
            xs,
            best_mean - best_std,
            best_mean + best_std,
            color=colour,
            alpha=0.2,
            linewidth=0,
            gid=f"{tag}:band",
        )
        (line,) = ax.plot(
            xs,
            best_mean,
            color=colour,
            linewidth=2.2,
            marker=_marker(len(xs)),
            markersize=4,
            gid=f"{tag}:best",
        )
        ax.plot(xs, mean_mean, color=colour, linewidth=1.3, linestyle="--", gid=f"{tag}:mean")
        what = f"mean of {len(group)} run{'s' * (len(group) > 1)}"
        handles.append((band, line))
        labels.append(
            f"{base[k]} · {_seeds([run.seed for run in group])}\n"
            + (f"({what}; {extras[k]})" if extras[k] else f"({what})")
        )
    handles.append(Patch(visible=False))
    labels.append("")
    handles.append((Patch(color="grey", alpha=0.3), Line2D([], [], color="black", linewidth=2.2)))
    labels.append("best fitness, mean ± 1 std\nacross seeds")
    handles.append(Line2D([], [], color="black", linewidth=1.3, linestyle="--"))
    labels.append("population mean,\nmean across seeds")
    for reference in _reference_lines(ax, runs):
        handles.append(reference)
        labels.append(str(reference.get_label()))
    ax.legend(handles, labels, **LEGEND)
    if not truncated:
        return ""
    if len(groups) > 1:
        return "each group over the range all its runs cover"
    end = {
        "generation": f"generation {xs[-1]:.0f}",
        "env_steps": f"{EngFormatter(sep='')(xs[-1])} env steps",
        "seconds": f"{xs[-1]:.1f} s",
    }[x]
    return f"up to {end}, the range all {len(runs)} runs cover"


def _common(values: Sequence[Any]) -> Any | None:
    return values[0] if len(set(values)) == 1 else None


def _y_label(runs: Sequence[RunHistory]) -> str:
    """The y axis: returns, and what a fitness is a mean of."""
    episodes = _common([run.config.evaluation.episodes for run in runs])
    if episodes is None:
        return "return (fitness: mean over training episodes)"
    return f"return (fitness: mean of {episodes} episode{'s' * (episodes > 1)})"


def _progress(run: RunHistory) -> str:
    c = run.columns
    generations = len(run)
    return (
        f"run {run.name}: {generations} generation{'s' * (generations > 1)}, "
        f"{int(c['env_steps'][-1]):,} env steps, {c['seconds'][-1]:.1f} s"
    )


def figure(
    runs: Sequence[str | os.PathLike[str] | RunHistory | Run],
    x: str = "generation",
    aggregate: bool = False,
) -> Figure:
    """The fitness figure of one run, an overlay of several, or their mean across seeds.

    Args:
        runs: run directories (e.g. `populations/NAME`), `evolve.Run`s, or `RunHistory`s.
        x: the x axis: `generation`, `env_steps` or `seconds` (see `X_AXES`).
        aggregate: draw runs that differ only in seed as one curve, the mean across seeds with a
            +-1 std band (over the range every run of a group covers).

    Returns:
        The matplotlib figure, sized for a slide. Its lines, bands and points carry gids
        `NAME:best`, `NAME:mean`, `NAME:median`, `NAME:band`, `NAME:eval_return` (`groupK:...` when
        aggregated), `target` and `threshold`, so that code can find them.

    Raises:
        UsageError: no such run, an empty or malformed history, an unknown x axis.

    """
    if x not in X_AXES:
        raise UsageError(f"x axis {x!r}: must be one of {', '.join(X_AXES)}")
    if not runs:
        raise UsageError("no runs to plot")
    histories = [_history(run) for run in runs]
    with rc_context(STYLE):
        fig, ax = new_figure()
        envs_shown = _common([run.env_id for run in histories])
        if aggregate:
            subtitle = _aggregate(ax, histories, x)
            n_groups = len(_groups(histories))
            what = "best fitness, mean across seeds" + (f" ({n_groups} groups)" * (n_groups > 1))
            title = f"{envs_shown}: {what}" if envs_shown else what.capitalize()
        elif len(histories) == 1:
            run = histories[0]
            _single(ax, run, x)
            title = f"{run.env_id} · {run.algorithm} · seed {run.seed}"
            subtitle = _progress(run)
        else:
            _overlay(ax, histories, x)
            subtitle = ""
            what = f"best and mean fitness of {len(histories)} runs"
            title = f"{envs_shown}: {what}" if envs_shown else what.capitalize()
        fig.suptitle(title, fontweight="bold")
        ax.set_title(subtitle, color="#444444")
        ax.set_xlabel(X_AXES[x])
        ax.set_ylabel(_y_label(histories))
        if x == "generation":
            ax.xaxis.set_major_locator(MaxNLocator(integer=True, min_n_ticks=1))
        elif x == "env_steps":
            ax.xaxis.set_major_formatter(EngFormatter(sep=""))
        ax.margins(x=0.02)
        values = np.concatenate([run.columns[x] for run in histories])
        if values.min() == values.max():  # a single x value: a sensible window around it
            centre = float(values[0])
            half = 0.5 if x == "generation" else max(1.0, abs(centre) * 0.2)
            ax.set_xlim(centre - half, centre + half)
    return fig


def default_out(names: Sequence[str], aggregate: bool = False) -> Path:
    """`plots/NAME.png`; several runs join their names with `+` (shortened when long).

    >>> str(default_out(["a"])), str(default_out(["a", "b"], aggregate=True))
    ('plots/a.png', 'plots/a+b-aggregate.png')
    """
    stem = "+".join(names)
    if len(stem) > 120:
        stem = f"{names[0]}+{len(names) - 1}-more"
    return Path("plots") / f"{stem}{'-aggregate' * aggregate}.png"
