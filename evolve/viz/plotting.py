"""Figures from run directories: fitness per generation, overlays of runs, and seed aggregates.

A run's figure shows, per generation, the best fitness so far, the population's mean and median
in a band from its lowest to its highest fitness (every point of it a fitness some individual
had), the champion's held-out returns where they were measured, and the target. Several runs
overlay their best-so-far (solid) and mean (dashed) curves, one colour per run, with a legend
naming env, algorithm and seed; more than `panels.CROWDED` runs get a panel each, on shared axes.
With `aggregate=True`, runs whose configurations differ only in the seed are drawn as one curve:
the median across seeds of the best so far in a band from the lowest seed to the highest, every
point over all the group's seeds (`evolve.viz.seeds` says how runs that stopped are counted);
more than `panels.CROWDED` groups of several algorithm families get a panel per family.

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
from evolve.style import (
    BEST,
    FIGURE_LEGEND,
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
from evolve.viz.panels import CROWDED, by_family, grid
from evolve.viz.seeds import SeedBand, SeedCurve, band, draw, draw_context
from evolve.viz.seeds import legend as seed_legend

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


def best_so_far(run: RunHistory) -> np.ndarray:
    """The best fitness of any generation up to each one (NaN until one has a valid individual).

    A run's `best` column is the best of each generation; under noisy fitness it falls as well
    as rises, and a figure that says "best" shows the best so far.
    """
    return np.fmax.accumulate(run.columns["best"])


def _solved(run: RunHistory) -> bool:
    """The run reached its (finite) target on held-out episodes, which stopped it."""
    target = run.config.run.target
    returns = run.columns["eval_return"]
    if target is None or not math.isfinite(target) or np.isnan(returns).all():
        return False
    return bool(np.nanmax(returns) >= target)


def _single(ax: Axes, run: RunHistory, x: str) -> tuple[list[Any], list[str]]:
    c = run.columns
    xs, low, high = c[x], c["min"], c["best"]
    marker = _marker(len(run))
    band = ax.fill_between(
        xs, low, high, color=MEAN, alpha=0.15, linewidth=0, gid=f"{run.name}:band"
    )
    if len(run) == 1:  # a band of one point has no width: show the range as a bar
        ax.vlines(xs, low, high, color=MEAN, alpha=0.3, linewidth=10)
    (mean_line,) = ax.plot(
        xs, c["mean"], color=MEAN, linewidth=2, marker=marker, markersize=4, gid=f"{run.name}:mean"
    )
    (median_line,) = ax.plot(
        xs,
        c["median"],
        color=MEDIAN,
        linewidth=1.6,
        linestyle="--",
        marker="x" if len(run) == 1 else "",
        gid=f"{run.name}:median",
    )
    (best_line,) = ax.plot(
        xs,
        best_so_far(run),
        color=BEST,
        linewidth=2.2,
        marker=marker,
        markersize=4,
        gid=f"{run.name}:best",
    )
    handles: list[Any] = [best_line, mean_line, median_line, band]
    labels = [
        "best fitness so far",
        "population mean",
        "population median",
        "population, lowest to highest",
    ]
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
    return handles, labels


def _overlay(ax: Axes, runs: Sequence[RunHistory], x: str, colours_: Sequence[Any]) -> bool:
    """Each run's best so far (solid), mean (dashed) and held-out returns; any held-out drawn."""
    any_heldout = False
    for run, colour in zip(runs, colours_, strict=True):
        c = run.columns
        ax.plot(
            c[x],
            best_so_far(run),
            color=colour,
            linewidth=2.2,
            marker=_marker(len(run)),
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
    return any_heldout


def _overlay_legend(
    runs: Sequence[RunHistory], colours_: Sequence[Any], heldout: bool
) -> tuple[list[Any], list[str]]:
    handles: list[Any] = [Line2D([], [], color=c, linewidth=2.2) for c in colours_]
    labels = _labels(runs)
    handles.append(Patch(visible=False))
    labels.append("")
    handles.append(Line2D([], [], color="black", linewidth=2.2))
    labels.append("best fitness so far")
    handles.append(Line2D([], [], color="black", linewidth=1.3, linestyle="--"))
    labels.append("population mean")
    if heldout:
        handles.append(
            Line2D([], [], color="grey", marker="D", markeredgecolor="black", linestyle="")
        )
        labels.append("champion's held-out return")
    return handles, labels


def _groups(runs: Sequence[RunHistory]) -> list[list[RunHistory]]:
    """Runs grouped by configuration, the seed (and result-neutral settings) aside."""
    groups: dict[tuple[tuple[str, Any], ...], list[RunHistory]] = {}
    for run in runs:
        key = tuple(sorted((k, v) for k, v in _flat(run.config).items() if k not in NEUTRAL))
        groups.setdefault(key, []).append(run)
    return list(groups.values())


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


def group_bands(group: Sequence[RunHistory], x: str) -> tuple[SeedBand, SeedBand]:
    """The group's best so far and population mean across seeds (see `evolve.viz.seeds`).

    Returns:
        best: the median and min-max of the seeds' best fitness so far.
        mean: the same of the seeds' population means, at the same x.

    """
    end = max(float(run.columns[x][-1]) for run in group)
    bands = [
        band([SeedCurve(run.columns[x], ys(run), _solved(run)) for run in group], end)
        for ys in (best_so_far, lambda run: run.columns["mean"])
    ]
    assert bands[0] is not None and bands[1] is not None  # every history has a row
    return bands[0], bands[1]


def _aggregate_panel(
    ax: Axes, groups: Sequence[tuple[int, list[RunHistory], Any]], x: str, others: list[SeedBand]
) -> list[SeedBand]:
    """Each group's median and min-max (gids `groupK:...`), the others' medians in grey."""
    steps = x != "generation"  # between generations there is no value; between steps, the last
    for other in others:
        draw_context(ax, other, steps)
    drawn = []
    for k, group, colour in groups:
        best, mean = group_bands(group, x)
        draw(ax, best, colour, f"group{k}", line="best", steps=steps)
        ax.plot(
            mean.xs,
            mean.median,
            color=colour,
            linewidth=1.3,
            linestyle="--",
            drawstyle="steps-post" if steps else "default",
            gid=f"group{k}:mean",
        )
        drawn.append(best)
    return drawn


def _aggregate(
    axes: Sequence[Axes], families: dict[str, list[int]], runs: Sequence[RunHistory], x: str
) -> tuple[list[Any], list[str], str]:
    """One curve per group of seeds, on one panel per family; legend handles, labels and a note."""
    groups = _groups(runs)
    heads = [group[0] for group in groups]
    base = [f"{run.env_id} · {run.algorithm}" for run in heads]
    extras = _differences(heads) if len(set(base)) < len(base) else [""] * len(heads)
    palette = colours(len(groups))
    medians = [group_bands(group, x)[0] for group in groups]
    drawn: list[SeedBand] = []
    for ax, (family, members) in zip(axes, families.items(), strict=True):
        others = [m for k, m in enumerate(medians) if k not in members and len(families) > 1]
        drawn += _aggregate_panel(ax, [(k, groups[k], palette[k]) for k in members], x, others)
        ax.set_title(family, fontweight="bold")
    handles: list[Any] = []
    labels: list[str] = []
    for k, group in enumerate(groups):
        what = f"median of {len(group)} run{'s' * (len(group) > 1)}"
        handles.append((Patch(color=palette[k], alpha=0.2), Line2D([], [], color=palette[k])))
        labels.append(
            f"{base[k]} · {_seeds([run.seed for run in group])}\n"
            + (f"({what}; {extras[k]})" if extras[k] else f"({what})")
        )
    handles += [Patch(visible=False), Line2D([], [], color="black", linewidth=2.2)]
    labels += ["", "best fitness so far,\nmedian across seeds"]
    handles.append(Line2D([], [], color="black", linewidth=1.3, linestyle="--"))
    labels.append("population mean,\nmedian across seeds")
    marks = seed_legend(drawn)
    handles += marks[0]
    labels += marks[1]
    if not any(d.cut for d in drawn):
        return handles, labels, ""
    if len(groups) > 1:
        return handles, labels, "a curve ends where its first run short of the target stopped"
    stop = medians[0].xs[-1]
    end = {
        "generation": f"generation {stop:.0f}",
        "env_steps": f"{EngFormatter(sep='')(stop)} env steps",
        "seconds": f"{stop:.1f} s",
    }[x]
    return handles, labels, f"up to {end}, where a run short of the target stopped"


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


def _panels(histories: Sequence[RunHistory], aggregate: bool) -> dict[str, list[int]]:
    """Panel title -> the runs (or, aggregated, the groups) it draws; one untitled when few."""
    if aggregate:
        groups = _groups(histories)
        families = by_family([group[0].algorithm for group in groups])
        if len(groups) <= CROWDED or len(families) == 1:
            return {"": list(range(len(groups)))}
        return {
            family: [k for k, g in enumerate(groups) if g[0].algorithm in members]
            for family, members in families.items()
        }
    if len(histories) <= CROWDED:
        return {"": list(range(len(histories)))}
    return {label: [k] for k, label in enumerate(_short_labels(histories))}


def _short_labels(runs: Sequence[RunHistory]) -> list[str]:
    """The runs' labels without the parts all share (`seed 3`: the title names env and algorithm)."""
    labels = _labels(runs)
    shared = set.intersection(*(set(label.split(" · ")) for label in labels))
    return [" · ".join(p for p in label.split(" · ") if p not in shared) for label in labels]


def _axes(panels: int) -> list[Axes]:
    """One slide-sized axes, or panels on shared axes, up to 5 a row."""
    if panels == 1:
        return [new_figure()[1]]
    columns = min(panels, 5)
    rows = grid(-(-panels // columns), columns, sharex=True, used=panels)
    return [ax for row in rows for ax in row][:panels]


def _draw(
    axes: Sequence[Axes],
    panels: dict[str, list[int]],
    runs: Sequence[RunHistory],
    x: str,
    aggregate: bool,
) -> tuple[list[Any], list[str], str, str]:
    """Draw the curves; legend handles and labels, the title and the subtitle."""
    envs_shown = _common([run.env_id for run in runs])
    if aggregate:
        handles, labels, subtitle = _aggregate(axes, panels, runs, x)
        n_groups = len(_groups(runs))
        what = "best fitness so far, median across seeds" + (
            f" ({n_groups} groups)" * (n_groups > 1)
        )
        return (
            handles,
            labels,
            f"{envs_shown}: {what}" if envs_shown else what.capitalize(),
            subtitle,
        )
    if len(runs) == 1:
        run = runs[0]
        handles, labels = _single(axes[0], run, x)
        return handles, labels, f"{run.env_id} · {run.algorithm} · seed {run.seed}", _progress(run)
    palette = colours(len(runs))
    heldout = False
    for ax, (title, members) in zip(axes, panels.items(), strict=True):
        heldout |= _overlay(ax, [runs[k] for k in members], x, [palette[k] for k in members])
        ax.set_title(title, fontsize="small")
    handles, labels = _overlay_legend(runs, palette, heldout)
    if len(panels) > 1:  # the panels' titles name the runs
        handles, labels = handles[len(runs) + 1 :], labels[len(runs) + 1 :]
    what = f"best so far and mean fitness of {len(runs)} runs"
    return handles, labels, f"{envs_shown}: {what}" if envs_shown else what.capitalize(), ""


def figure(
    runs: Sequence[str | os.PathLike[str] | RunHistory | Run],
    x: str = "generation",
    aggregate: bool = False,
) -> Figure:
    """The fitness figure of one run, an overlay of several, or their median across seeds.

    Args:
        runs: run directories (e.g. `populations/NAME`), `evolve.Run`s, or `RunHistory`s.
        x: the x axis: `generation`, `env_steps` or `seconds` (see `X_AXES`).
        aggregate: draw runs that differ only in seed as one curve: the median across seeds with
            a band from the lowest seed to the highest (`evolve.viz.seeds`).

    Returns:
        The matplotlib figure, sized for a slide (taller with two rows of panels). Its lines,
        bands and points carry gids `NAME:best` (the best so far), `NAME:mean`, `NAME:median`,
        `NAME:band`, `NAME:eval_return` (`groupK:best`, `:mean`, `:band`, `:stops`, `:cut` when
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
        panels = _panels(histories, aggregate)
        axes = _axes(len(panels))
        fig = axes[0].get_figure()
        assert isinstance(fig, Figure)
        handles, labels, title, subtitle = _draw(axes, panels, histories, x, aggregate)
        for ax in axes:
            references = _reference_lines(ax, histories)
        handles += references
        labels += [str(line.get_label()) for line in references]
        if len(axes) == 1:
            axes[0].legend(handles, labels, **LEGEND)
            axes[0].set_title(subtitle, color="#444444")
            axes[0].set_xlabel(X_AXES[x])
            axes[0].set_ylabel(_y_label(histories))
        else:
            fig.legend(handles, labels, **FIGURE_LEGEND)
            fig.supxlabel(X_AXES[x])
            fig.supylabel(_y_label(histories))
            title += f"\n{subtitle}" * bool(subtitle)
        fig.suptitle(title, fontweight="bold")
        _x_axis(axes, histories, x)
    return fig


def _x_axis(axes: Sequence[Axes], runs: Sequence[RunHistory], x: str) -> None:
    """Ticks that suit the axis; a window around a single x value."""
    for ax in axes:
        if x == "generation":
            ax.xaxis.set_major_locator(MaxNLocator(integer=True, min_n_ticks=1))
        elif x == "env_steps":
            ax.xaxis.set_major_formatter(EngFormatter(sep=""))
        ax.margins(x=0.02)
    values = np.concatenate([run.columns[x] for run in runs])
    if values.min() == values.max():  # a single x value: a sensible window around it
        centre = float(values[0])
        half = 0.5 if x == "generation" else max(1.0, abs(centre) * 0.2)
        axes[0].set_xlim(centre - half, centre + half)


def default_out(names: Sequence[str], aggregate: bool = False) -> Path:
    """`plots/NAME.png`; several runs join their names with `+` (shortened when long).

    >>> str(default_out(["a"])), str(default_out(["a", "b"], aggregate=True))
    ('plots/a.png', 'plots/a+b-aggregate.png')
    """
    stem = "+".join(names)
    if len(stem) > 120:
        stem = f"{names[0]}+{len(names) - 1}-more"
    return Path("plots") / f"{stem}{'-aggregate' * aggregate}.png"
