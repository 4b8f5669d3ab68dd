"""`evolve compare`: evolution and gradients on the same training env-step budget.

Every (algorithm, seed) run gets the same `--max-env-steps` budget and a generation limit that
never binds first; the runs are spread over worker processes (one run per worker at a time, each
evaluating serially) and saved in the populations directory like any other run. The figure shows
the held-out champion return against training env steps and against wall-clock seconds, the
median across seeds in a band from the lowest seed to the highest, one colour per algorithm,
every point over all the seeds (`evolve.viz.seeds`: a run that reached the target is held at its
last held-out return, a curve ends where a run stopped short of it), in panels per algorithm
family when there are more than `panels.CROWDED` algorithms. Every run measures its champion's held-out
return each time its training env steps pass another 1/EVALUATIONS of the budget (so every
algorithm is measured equally often in env steps, whatever its generation size) and as soon as
the champion's training fitness reaches the target (so a solved run is caught when it is solved).
The table gives, per algorithm, the env steps and seconds to reach the target (median over the
seeds that reached it, how many did, and the worst seed's: "not reached" when one did not) and the
final held-out return (mean +- std over seeds, and the worst seed's).
"""

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import EngFormatter

from evolve import api
from evolve.config import Config, load_file
from evolve.core import rundir
from evolve.core.results import read_history
from evolve.errors import RunFailure, UsageError
from evolve.evaluation.pool import WorkerPool
from evolve.evaluation.scheduler import TaskLost
from evolve.style import FIGURE_LEGEND, STYLE, colours
from evolve.viz.panels import CROWDED, by_family, grid
from evolve.viz.seeds import SeedBand, SeedCurve, band, draw, draw_context
from evolve.viz.seeds import legend as seed_legend

EVALUATIONS = 30
"""Held-out evaluations along the budget, for the curves."""
MAX_SEEDS = 1000
"""The most seeds a comparison runs (each is a run of every algorithm, with its own directory)."""


@dataclass(frozen=True)
class Job:
    """One (algorithm, seed) run of a comparison."""

    algorithm: str
    seed: int
    name: str


def _config(source: str | None, env_id: str | None, job: Job, budget: int) -> Config:
    """A job's config: the preset or file (on the env), the budget, a limit that never binds."""
    overrides = {
        **({"env.id": env_id} if env_id else {}),
        "run.algorithm": job.algorithm,
        "run.seed": job.seed,
        "run.max_env_steps": budget,
        "run.generations": 10**9,
        "run.eval_every": 0,
        "run.eval_every_steps": max(1, budget // EVALUATIONS),
        "evaluation.backend": "serial",
    }
    sources = api.load_source(source)
    api.add_overrides(sources, overrides, "evolve compare")
    return api.config_from_sources(sources)


def _noop() -> None:
    pass


def _run(source: str | None, env_id: str | None, job: Job, budget: int, parent: str) -> str:
    api.run(_config(source, env_id, job, budget), name=job.name, directory=parent)
    return job.name


@dataclass
class Curve:
    """One run's held-out returns with the training env steps and seconds they were measured at."""

    job: Job
    env_steps: np.ndarray
    seconds: np.ndarray
    returns: np.ndarray
    target: float

    def reached(self) -> int | None:
        """Index of the first held-out return at or above the target."""
        hits = np.flatnonzero(self.returns >= self.target)
        return int(hits[0]) if hits.size else None


def _curve(parent: Path, job: Job) -> Curve:
    cfg = load_file(parent / job.name / rundir.CONFIG_FILE)
    columns = read_history(parent / job.name)
    rows = ~np.isnan(columns["eval_return"])
    return Curve(
        job,
        columns["env_steps"][rows],
        columns["seconds"][rows],
        columns["eval_return"][rows],
        math.inf if cfg.run.target is None else cfg.run.target,
    )


def run_all(
    source: str | None,
    env_id: str | None,
    algorithms: list[str],
    seeds: int,
    budget: int,
    parent: Path,
    workers: int,
    on_done: Callable[[str], None] | None = None,
) -> list[Curve]:
    """Run every (algorithm, seed) on the budget, `workers` runs at a time; their curves.

    Every run starts from the preset or config file `source` (None: `cartpole`), on `env_id`
    (None: the source's env). `on_done(name)` is called as each run ends.
    """
    stamp = time.strftime("%Y%m%d-%H%M%S")
    env = env_id or api.make_config(source).env.id
    short = rundir.default_name(env, "x", 0).split("-x-")[0]
    jobs = [
        Job(a, s, f"compare-{short}-{a}-s{s}-{stamp}") for a in algorithms for s in range(seeds)
    ]
    for job in jobs[::seeds]:  # fail fast on a bad env or algorithm, before any process starts
        _config(source, env_id, job, budget)  # (once per algorithm: the seed changes nothing)
    pool = WorkerPool(min(workers, len(jobs)), _noop, retries=1)
    try:
        tasks = [(source, env_id, job, budget, str(parent)) for job in jobs]
        done = None if on_done is None else (lambda _, name: on_done(name))
        pool.map(_run, tasks, deadline=24 * 3600.0, on_result=done)
    except TaskLost as lost:
        raise RunFailure(f"compare: run {jobs[lost.index].name} failed: {lost.reason}") from lost
    finally:
        pool.close()
    return [_curve(parent, job) for job in jobs]


AXES = (
    ("env_steps", "training env steps"),
    ("seconds", "wall-clock seconds (with held-out evaluations)"),
)
"""The comparison's x axes: Curve attribute and label, one row of panels each."""


def _seed_curves(group: list[Curve], x: str) -> list[SeedCurve]:
    """The group's seeds that measured a held-out return, as step curves on `x`."""
    return [
        SeedCurve(getattr(c, x), c.returns, c.reached() is not None)
        for c in group
        if c.returns.size
    ]


def _label(algorithm: str, group: list[Curve]) -> str:
    """The legend's entry: the seeds behind every point, and those that never measured."""
    measured = sum(1 for c in group if c.returns.size)
    text = f"{algorithm} ({measured} seed{'s' * (measured != 1)}"
    missing = len(group) - measured
    return text + (f"; {missing} without a held-out return)" if missing else ")")


def figure(curves: list[Curve], env_id: str, budget: int) -> Figure:
    """Held-out return against env steps and seconds: the median and min-max of the seeds.

    Up to `panels.CROWDED` algorithms share two panels (env steps, seconds); more get a column
    of two per family (`panels.FAMILIES`), each drawing the others' medians in grey behind its
    own, all on one y axis.
    """
    algorithms = list(dict.fromkeys(c.job.algorithm for c in curves))
    groups = {a: [c for c in curves if c.job.algorithm == a] for a in algorithms}
    colour = dict(zip(algorithms, colours(len(algorithms)), strict=True))
    crowded = len(algorithms) > CROWDED and len(by_family(algorithms)) > 1
    families = by_family(algorithms) if crowded else {"": algorithms}
    drawn: list[SeedBand] = []
    with rc_context(STYLE):
        if crowded:
            axes = grid(len(AXES), len(families), sharex="row")
        else:
            axes = [[ax] for ax in grid(1, len(AXES), sharex=False)[0]]
        for row, (x, label) in zip(axes, AXES, strict=True):
            end = max(float(getattr(c, x).max(initial=0)) for c in curves) or 1.0
            rights = []
            for ax, (family, members) in zip(row, families.items(), strict=True):
                others = [a for a in algorithms if a not in members] if crowded else []
                bands, right = _panel(ax, x, members, others, groups, colour, end)
                drawn += bands
                rights.append(right)
                ax.set_title(family if x == AXES[0][0] else "", fontweight="bold")
                ax.set_xlabel(label if not crowded else label.split(" (")[0])
            if crowded or x == AXES[0][0]:
                row[0].set_ylabel("held-out champion return")
            row[0].set_xlim(0, (max(rights) or end) * 1.02)  # the row shares its x axis
        fig = axes[0][0].get_figure()
        assert isinstance(fig, Figure)
        fig.legend(*_legend(algorithms, groups, colour, drawn, curves[0].target), **FIGURE_LEGEND)
        fig.suptitle(
            f"{env_id}: evolution vs gradients on {budget:,} training env steps", fontweight="bold"
        )
    return fig


def _panel(
    ax: Axes,
    x: str,
    members: list[str],
    others: list[str],
    groups: dict[str, list[Curve]],
    colour: dict[str, Any],
    end: float,
) -> tuple[list[SeedBand], float]:
    """One panel: the others' medians in grey, the members' bands; the bands, the right end."""
    for other in others:
        context = band(_seed_curves(groups[other], x), end)
        if context is not None:
            draw_context(ax, context)
    drawn = []
    for algorithm in members:
        own = band(_seed_curves(groups[algorithm], x), end)
        if own is not None:
            draw(ax, own, colour[algorithm], f"{algorithm}:{x}")
            drawn.append(own)
    target = next(iter(groups.values()))[0].target
    if math.isfinite(target):
        ax.axhline(target, color="#999999", linestyle="--", gid="target")
    if x == "env_steps":
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # 500k, 1M: short at any budget
    return drawn, max((float(d.xs[-1]) for d in drawn), default=0.0)


def _legend(
    algorithms: list[str],
    groups: dict[str, list[Curve]],
    colour: dict[str, Any],
    drawn: list[SeedBand],
    target: float,
) -> tuple[list[Any], list[str]]:
    """Handles and labels: each algorithm, what line and band are, the marks, the target."""
    handles: list[Any] = [
        (Patch(color=colour[a], alpha=0.2), Line2D([], [], color=colour[a])) for a in algorithms
    ]
    labels = [_label(a, groups[a]) for a in algorithms]
    handles += [Patch(visible=False), Line2D([], [], color="black")]
    labels += ["", "median over seeds"]
    marks = seed_legend(drawn)
    handles += marks[0]
    labels += marks[1]
    if math.isfinite(target):
        handles.append(Line2D([], [], color="#999999", linestyle="--"))
        labels.append(f"target {target:g}")
    return handles, labels


def table(curves: list[Curve]) -> list[dict[str, Any]]:
    """Per algorithm: steps and seconds to the target, seeds that reached it, final return.

    Steps and seconds are medians over the seeds that reached the target, beside the worst
    seed's (None when a seed did not reach it); the final held-out return is the mean and std
    over seeds of each run's last held-out return, beside the lowest.
    """
    rows = []
    for algorithm in dict.fromkeys(c.job.algorithm for c in curves):
        group = [c for c in curves if c.job.algorithm == algorithm]
        hits = np.array(
            [(c.env_steps[i], c.seconds[i]) for c in group if (i := c.reached()) is not None]
        ).reshape(-1, 2)
        every = len(hits) == len(group)
        final = np.array([c.returns[-1] for c in group if c.returns.size])
        rows.append(
            {
                "algorithm": algorithm,
                "reached": f"{len(hits)}/{len(group)}",
                "env_steps_to_target": float(np.median(hits[:, 0])) if len(hits) else None,
                "env_steps_worst": float(hits[:, 0].max()) if len(hits) and every else None,
                "seconds_to_target": float(np.median(hits[:, 1])) if len(hits) else None,
                "seconds_worst": float(hits[:, 1].max()) if len(hits) and every else None,
                "final_mean": float(final.mean()) if final.size else None,
                "final_std": float(final.std()) if final.size else None,
                "final_worst": float(final.min()) if final.size else None,
            }
        )
    return rows


def _with_worst(median: float | None, worst: float | None, fmt: str) -> str:
    """`median (worst W)`, `median (worst: not reached)`, or `-` when no seed reached it."""
    if median is None:
        return "-"
    return f"{median:{fmt}} (worst {'not reached' if worst is None else format(worst, fmt)})"


def format_table(rows: list[dict[str, Any]]) -> str:
    """The table as aligned text (Markdown-compatible)."""
    lines = [
        "| algorithm | reached target | env steps to target: median (worst) "
        "| seconds to target: median (worst) | final held-out return (worst) |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        steps = _with_worst(r["env_steps_to_target"], r["env_steps_worst"], ",.0f")
        secs = _with_worst(r["seconds_to_target"], r["seconds_worst"], ".1f")
        final = (
            "-"
            if r["final_mean"] is None
            else f"{r['final_mean']:.1f} ± {r['final_std']:.1f} ({r['final_worst']:.1f})"
        )
        lines.append(f"| {r['algorithm']} | {r['reached']} | {steps} | {secs} | {final} |")
    return "\n".join(lines)


def check_algorithms(text: str, known: list[str]) -> list[str]:
    """Parse `--algos a,b,c`; one line naming an unknown one."""
    names = [a.strip() for a in text.split(",") if a.strip()]
    unknown = [a for a in names if a not in known]
    if not names or unknown:
        raise UsageError(
            f"--algos {text}: unknown algorithm {', '.join(unknown) or '(none)'} "
            f"(known: {', '.join(known)})"
        )
    return list(dict.fromkeys(names))
