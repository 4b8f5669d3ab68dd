"""The `plot` and `replay` commands: figures of runs, and the champion as an animated GIF.

`evolve plot NAME --FLAG` draws a figure an algorithm brings for one of its runs (see
`evolve.algorithms.Plot`; NEAT's `--species` and `--network`). Bad input (no such run, an empty
history, an unknown format, a run without a champion, an algorithm's figure of another
algorithm's run or of several runs) raises `UsageError`, which `evolve.cli.main` turns into one
line on stderr and exit 2.
"""

import argparse
from pathlib import Path

from evolve.config import load_file
from evolve.core import rundir
from evolve.core.registry import ALGORITHMS, Plot, load_target
from evolve.errors import UsageError


def _algorithm_plot(args: argparse.Namespace) -> tuple[str, Plot] | None:
    """The algorithm's figure a flag asked for, with the algorithm's name; None for none."""
    for name, entry in ALGORITHMS.entries.items():
        for figure in entry.plots:
            if getattr(args, figure.flag.replace("-", "_"), False):
                return name, figure
    return None


def plot(args: argparse.Namespace) -> int:
    """`evolve plot`."""
    from evolve import style
    from evolve.viz import plotting

    own = _algorithm_plot(args)
    if own is not None:
        return _own_plot(args, *own)
    run_dirs = [rundir.find(Path(args.dir), name) for name in args.names]
    names = [run_dir.name for run_dir in run_dirs]
    out = style.check_out(args.out or plotting.default_out(names, args.aggregate))
    fig = plotting.figure(run_dirs, x=args.x or "generation", aggregate=args.aggregate)
    style.save(fig, out)
    print(f"wrote {out}")
    return 0


def _own_plot(args: argparse.Namespace, algorithm: str, figure: Plot) -> int:
    """`plot NAME --FLAG`: one figure an algorithm draws of one of its runs."""
    from evolve import style

    flag = f"--{figure.flag}"
    if len(args.names) > 1:
        raise UsageError(f"{flag} plots one run, not {len(args.names)}: {' '.join(args.names)}")
    for other, used in (("--aggregate", args.aggregate), ("--x", args.x is not None)):
        if used:
            raise UsageError(
                f"{flag} draws one {algorithm} run; {other} is for fitness curves only"
            )
    run_dir = rundir.find(Path(args.dir), args.names[0])
    name = run_dir.name
    out = style.check_out(args.out or Path("plots") / f"{name}-{figure.flag}.png")
    ran = load_file(run_dir / rundir.CONFIG_FILE).run.algorithm
    if ran != algorithm:
        raise UsageError(f"run {name} is a {ran} run: {flag} draws {algorithm} runs only")
    style.save(load_target(figure.target)(run_dir), out)
    print(f"wrote {out}")
    return 0


def replay(args: argparse.Namespace) -> int:
    """`evolve replay`."""
    from evolve.cli.commands import trust_env_module
    from evolve.viz import replay as replays

    trust_env_module(args)

    run_dir = rundir.find(Path(args.dir), args.name)
    out = Path(args.out) if args.out else Path("plots") / f"{run_dir.name}.gif"
    episode = replays.replay_gif(run_dir, out, seed=args.seed, fps=args.fps)
    print(
        f"wrote {out}: {episode.env_id}, champion of {run_dir.name}, return "
        f"{episode.episode_return:.2f} in {episode.steps} steps ({episode.ending}), "
        f"{episode.frames} frames"
    )
    return 0
