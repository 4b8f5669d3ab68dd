"""The `run`, `resume`, `evaluate`, `export`, `list` and `compare` commands: thin layers over `evolve.api`."""

import argparse
import json
import math
import os
import sys
from pathlib import Path

from evolve import api
from evolve.cli.parser import RUN_FLAGS, algorithm_flags
from evolve.config import Config, Sources, load_source
from evolve.core import rundir
from evolve.core.reporters import ProgressLine, RunsLine
from evolve.core.results import Run, list_runs
from evolve.core.session import Reporter
from evolve.core.signals import GracefulStop
from evolve.errors import UsageError


def _shows_progress(args: argparse.Namespace) -> bool:
    """Progress on stderr: on a terminal, or anywhere with `--progress`; never with `--quiet`."""
    return not args.quiet and (args.progress or sys.stderr.isatty())


def _reporters(args: argparse.Namespace) -> list[Reporter]:
    reporters: list[Reporter] = [ProgressLine()] if _shows_progress(args) else []
    if args.tensorboard is not None:
        from evolve.core.tensorboard import TensorBoard

        reporters.append(TensorBoard(args.tensorboard))
    return reporters


def run_config(args: argparse.Namespace) -> Config:
    """The config of `evolve run`'s source and flags, validated and resolved."""
    sources: Sources = load_source(args.source)
    for flag, (section, key) in {**RUN_FLAGS, **algorithm_flags()}.items():
        value = getattr(args, flag)
        if value is not None:
            sources.set(section, key, value, f"--{flag.replace('_', '-')}")
    for assignment in args.set:
        sources.apply(assignment)
    if args.pop_size is not None:
        algorithm = sources.values.get(("run", "algorithm"), "ga")
        sources.set(str(algorithm), "pop_size", args.pop_size, "--pop-size")
    return api.config_from_sources(sources)


def _report(done: Run, stop: GracefulStop) -> int:
    """Print how the run ended; the exit code (128 + the signal after a graceful stop)."""
    outcome, cfg = done.outcome, done.config
    if outcome is None:
        raise RuntimeError("a run returned without its outcome")
    held = _last_held_out(done)
    verdict = "solved" if outcome.solved else f"stopped ({outcome.reason})"
    print(
        f"{verdict}: {cfg.env.id} with {cfg.run.algorithm} after {outcome.generations} generations, "
        f"{outcome.env_steps} env steps, {outcome.seconds:.1f} s; champion training "
        f"{outcome.champion_fitness:.2f}, last held-out {held} (target {cfg.run.target:g}); "
        f"run {done.path}"
    )
    if stop.requested:
        print(f"checkpoint written; continue with: evolve resume {done.name}", file=sys.stderr)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(stop.exit_code)  # now, not after the interpreter's exit, where a signal kills
    return 0


def _last_held_out(done: Run) -> str:
    """The run's latest held-out return and its generation, from its history (any generation)."""
    returns = done.history["eval_return"]
    measured = [i for i, value in enumerate(returns) if not math.isnan(value)]
    if not measured:
        return "not evaluated"
    last = measured[-1]
    return f"{returns[last]:.2f} at generation {int(done.history['generation'][last])}"


def trust_env_module(args: argparse.Namespace) -> None:
    """`--env-module MODULE`: import the module a saved run's `module:Id` env needs."""
    if args.env_module:
        from evolve.envs import import_module

        import_module(args.env_module)


def run(args: argparse.Namespace) -> int:
    """`evolve run`."""
    cfg = run_config(args)
    with GracefulStop() as stop:
        done = api.run(
            cfg, name=args.name, directory=args.dir, reporters=_reporters(args), stop=stop
        )
    return _report(done, stop)


def resume(args: argparse.Namespace) -> int:
    """`evolve resume`."""
    trust_env_module(args)
    with GracefulStop() as stop:
        done = api.resume(
            rundir.find(Path(args.dir), args.name),
            generations=args.generations,
            workers=args.workers,
            backend=args.backend,
            ray_address=args.ray_address,
            reporters=_reporters(args),
            stop=stop,
        )
    return _report(done, stop)


def evaluate(args: argparse.Namespace) -> int:
    """`evolve evaluate`."""
    trust_env_module(args)
    if (args.name is None) == (args.policy is None):
        raise UsageError("evaluate takes a run NAME or --policy NAME (one of them)")
    target = None if args.name is None else rundir.find(Path(args.dir), args.name)
    result = api.evaluate(
        target, policy=args.policy, env=args.env, episodes=args.episodes, seed=args.seed
    )
    if args.json:
        print(json.dumps(result))
        return 0
    threshold = result["threshold"]
    verdict = (
        "no reward threshold"
        if threshold is None
        else f"{'solved' if result['solved'] else 'not solved'} (threshold {threshold:g})"
    )
    print(
        f"{result['env']}, {result['policy']}: {result['episodes']} episodes, mean "
        f"{result['mean']:.2f} +- {result['std']:.2f}, min {result['min']:.2f}, max "
        f"{result['max']:.2f}; {verdict}"
    )
    return 0


def export(args: argparse.Namespace) -> int:
    """`evolve export`."""
    trust_env_module(args)
    run_dir = rundir.find(Path(args.dir), args.name)
    out = Path(args.out) if args.out else Path(f"{run_dir.name}.npz")
    meta = api.export(run_dir, out)
    network, champion = meta["network"], meta["champion"]
    print(
        f"wrote {out}: {network['kind']} champion of {run_dir.name} (generation "
        f"{champion['generation']}, fitness {champion['fitness']:.2f}) on {meta['env']}"
        + ("" if out.suffix.lower() == ".onnx" else "; load it with evolve.load_policy")
    )
    return 0


def listing(args: argparse.Namespace) -> int:
    """`evolve list`."""
    runs = [summary.as_dict() for summary in list_runs(Path(args.dir))]
    if args.json:
        print(json.dumps(runs))
        return 0
    if not runs:
        print(f"no runs in {args.dir}")
        return 0
    columns: tuple[str, ...] = ("name", "env", "algorithm", "generation", "best", "solved")
    columns += ("last_change", *(("problem",) if any(r["problem"] for r in runs) else ()))
    table = [columns] + [tuple("" if r[c] is None else str(r[c]) for c in columns) for r in runs]
    widths = [max(len(row[i]) for row in table) for i in range(len(columns))]
    for row in table:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())
    return 0


def compare(args: argparse.Namespace) -> int:
    """`evolve compare`."""
    from evolve import compare as comparison
    from evolve import style
    from evolve.core.registry import ALGORITHMS

    algorithms = comparison.check_algorithms(args.algos, list(ALGORITHMS))
    for flag, value in (("--seeds", args.seeds), ("--max-env-steps", args.max_env_steps)):
        if value < 1:
            raise UsageError(f"{flag} {value}: must be >= 1")
    if args.seeds > comparison.MAX_SEEDS:
        raise UsageError(
            f"--seeds {args.seeds}: at most {comparison.MAX_SEEDS} (each seed is one run of every "
            "algorithm)"
        )
    if args.workers < 0:
        raise UsageError(f"--workers {args.workers}: must be >= 0")
    env = args.env or api.make_config(args.source).env.id
    out = style.check_out(args.out or f"plots/compare-{env.split(':')[-1]}.png")
    parent = Path(args.dir)
    workers = args.workers or os.cpu_count() or 1
    line = RunsLine(len(algorithms) * args.seeds, workers) if _shows_progress(args) else None
    curves = comparison.run_all(
        args.source,
        env,
        algorithms,
        args.seeds,
        args.max_env_steps,
        parent,
        workers,
        None if line is None else line.run_done,
    )
    rows = comparison.table(curves)
    style.save(comparison.figure(curves, env, args.max_env_steps), out)
    if args.json:
        print(json.dumps(rows))
    else:
        print(comparison.format_table(rows))
        print(f"figure: {out}; runs: {', '.join(c.job.name for c in curves)} in {parent}")
    return 0
