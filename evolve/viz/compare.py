"""`evolve compare`: evolution and gradients on the same training env-step budget.

Every (algorithm, seed) run gets the same `--max-env-steps` budget and a generation limit that
never binds first; the runs are spread over worker processes (one run per worker at a time, each
evaluating serially) and saved in the populations directory like any other run. The figure shows
the held-out champion return against training env steps and against wall-clock seconds, the mean
across seeds with a band of +-1 std, one colour per algorithm; a run that reached the target
keeps its last held-out return to the end of the axis. Every run measures its champion's held-out
return each time its training env steps pass another 1/EVALUATIONS of the budget (so every
algorithm is measured equally often in env steps, whatever its generation size) and as soon as
the champion's training fitness reaches the target (so a solved run is caught when it is solved).
The table gives, per algorithm, the env steps and seconds to reach the target (median over the
seeds that reached it, how many did, and the worst seed's: "not reached" when one did not) and the
final held-out return (mean +- std over seeds, and the worst seed's).
"""

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import EngFormatter

from evolve import api
from evolve.config import Config, load_file
from evolve.core import rundir
from evolve.core.results import read_history
from evolve.errors import RunFailure, UsageError
from evolve.evaluation.pool import TaskLost, WorkerPool
from evolve.viz.plotting import mean_std
from evolve.viz.style import PALETTE, SIZE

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
) -> list[Curve]:
    """Run every (algorithm, seed) on the budget, `workers` runs at a time; their curves.

    Every run starts from the preset or config file `source` (None: `cartpole`), on `env_id`
    (None: the source's env).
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
        pool.map(_run, tasks, deadline=24 * 3600.0)
    except TaskLost as lost:
        raise RunFailure(f"compare: run {jobs[lost.index].name} failed: {lost.reason}") from lost
    finally:
        pool.close()
    return [_curve(parent, job) for job in jobs]


def _held(curve: Curve, x: str, grid: np.ndarray) -> np.ndarray:
    """The curve's held-out return at each grid point: the latest one measured by then.

    NaN before the first, and everywhere for a run that never measured one.
    """
    if not curve.returns.size:
        return np.full(grid.shape, np.nan)
    xs = getattr(curve, x)
    index = np.searchsorted(xs, grid, side="right") - 1
    return np.where(index >= 0, curve.returns[np.maximum(index, 0)], np.nan)


def figure(curves: list[Curve], env_id: str, budget: int) -> Figure:
    """Held-out return against env steps and against seconds; mean across seeds +- 1 std."""
    fig = Figure(figsize=SIZE, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2, sharey=True)
    algorithms = list(dict.fromkeys(c.job.algorithm for c in curves))
    last = {
        x: max(float(getattr(c, x).max(initial=0)) for c in curves)
        for x in ("env_steps", "seconds")
    }
    for ax, x, label in (
        (axes[0], "env_steps", "training env steps"),
        (axes[1], "seconds", "wall-clock seconds (training and held-out evaluation)"),
    ):
        end = last[x] * 1.02 or 1.0  # every curve is held at its last value to the right edge
        grid = np.linspace(0.0, end, 300)
        for colour, algorithm in zip(PALETTE, algorithms, strict=False):
            group = [c for c in curves if c.job.algorithm == algorithm]
            mean, std = mean_std(np.stack([_held(c, x, grid) for c in group]))
            ax.plot(grid, mean, color=colour, label=f"{algorithm} ({len(group)} seeds)")
            ax.fill_between(grid, mean - std, mean + std, color=colour, alpha=0.2, linewidth=0)
        target = curves[0].target
        if math.isfinite(target):
            ax.axhline(target, color="#999999", linestyle="--", label=f"target {target:g}")
        ax.set_xlabel(label)
        ax.set_xlim(0, end)
        ax.grid(alpha=0.3)
    axes[0].xaxis.set_major_formatter(EngFormatter(sep=""))  # 500k, 1M: short at any budget
    axes[0].set_ylabel("held-out champion return (mean over seeds, ±1 std)")
    axes[0].legend(loc="lower right")
    fig.suptitle(f"{env_id}: evolution vs gradients on {budget:,} training env steps")
    return fig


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
