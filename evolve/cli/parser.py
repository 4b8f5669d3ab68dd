"""The `evolve` command line's parser, built from argparse and the registry's names alone.

Nothing here imports numpy, gymnasium or matplotlib, so `evolve --version` and `--help` answer at
once; each command's handler (`commands`, `plot`) imports what it needs when it runs.
"""

from __future__ import annotations

import argparse
import re

from evolve.config.presets import preset_names
from evolve.core.registry import ALGORITHMS
from evolve.version import __version__

TYPE_CHECKING = False  # typing is not imported at start-up
if TYPE_CHECKING:
    from typing import Any, NoReturn

BACKENDS = ("serial", "process", "ray")

#: `evolve run` flags -> (section, key) they set (`--pop-size` sets the algorithm's `pop_size`).
RUN_FLAGS = {
    "env": ("env", "id"),
    "algo": ("run", "algorithm"),
    "seed": ("run", "seed"),
    "generations": ("run", "generations"),
    "episodes": ("evaluation", "episodes"),
    "workers": ("evaluation", "workers"),
    "backend": ("evaluation", "backend"),
    "ray_address": ("evaluation", "ray_address"),
    "target": ("run", "target"),
    "max_env_steps": ("run", "max_env_steps"),
    "max_episode_steps": ("env", "max_episode_steps"),
    "checkpoint_every": ("run", "checkpoint_every"),
}

#: Each command's handler, `module:function`, imported when the command runs.
HANDLERS = {
    "run": "evolve.cli.commands:run",
    "resume": "evolve.cli.commands:resume",
    "evaluate": "evolve.cli.commands:evaluate",
    "export": "evolve.cli.commands:export",
    "list": "evolve.cli.commands:listing",
    "compare": "evolve.cli.commands:compare",
    "plot": "evolve.cli.plot:plot",
    "replay": "evolve.cli.plot:replay",
}


class _Parser(argparse.ArgumentParser):
    """Errors as one line; `-1e9`, `-.5` or `-inf` after a flag are its value, not a flag."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # argparse's own pattern knows only -N and -N.N (no option of ours looks like a number)
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)(e[-+]?\d+)?$|^-inf(inity)?$", re.IGNORECASE
        )

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def algorithm_flags() -> dict[str, tuple[str, str]]:
    """Flags the algorithms bring to `evolve run` (e.g. `--neat-config`): dest -> (section, key)."""
    flags = {}
    for name, entry in ALGORITHMS.entries.items():
        for flag in entry.flags:
            flags[flag.name.lstrip("-").replace("-", "_")] = (name, flag.key)
    return flags


def _env_module_flag(command: argparse.ArgumentParser) -> None:
    command.add_argument(
        "--env-module",
        metavar="MODULE",
        help="import MODULE for a run on a MODULE:Id env (a saved run never imports it itself)",
    )


def _progress_flags(command: argparse.ArgumentParser) -> None:
    shown = command.add_mutually_exclusive_group()
    shown.add_argument(
        "--progress",
        action="store_true",
        help="progress lines on stderr even where it is not a terminal (a log, a pipe)",
    )
    shown.add_argument("--quiet", action="store_true", help="no progress lines")


def _monitoring_flags(command: argparse.ArgumentParser) -> None:
    _progress_flags(command)
    command.add_argument(
        "--tensorboard",
        metavar="DIR",
        help="write TensorBoard event files to DIR/NAME as the run goes (evolve-gym[tensorboard])",
    )


def _run_parser(commands: argparse._SubParsersAction[Any]) -> None:
    run = commands.add_parser(
        "run", help="evolve a population (default: the CartPole-v1 GA preset)"
    )
    run.add_argument(
        "source", nargs="?", help=f"preset ({', '.join(preset_names())}) or CONFIG.toml"
    )
    run.add_argument("--env", help="Gymnasium env id, or module:Id")
    run.add_argument("--algo", choices=tuple(ALGORITHMS), help="algorithm")
    run.add_argument("--seed", type=int)
    run.add_argument("--generations", type=int)
    run.add_argument("--pop-size", type=int)
    run.add_argument("--episodes", type=int, help="episodes per fitness evaluation")
    run.add_argument("--workers", type=int)
    run.add_argument("--backend", choices=BACKENDS)
    run.add_argument(
        "--ray-address", metavar="HOST:PORT", help="join this Ray cluster (--backend ray)"
    )
    run.add_argument("--name", help="run directory name (default: env-algo-seed-time)")
    run.add_argument("--dir", default="populations", help="populations directory")
    run.add_argument("--target", type=float, help="stop when the held-out return reaches R")
    run.add_argument("--max-env-steps", type=int, help="stop after N training env steps")
    run.add_argument("--max-episode-steps", type=int, help="episode step limit")
    run.add_argument("--checkpoint-every", type=int, help="checkpoint every N generations")
    for name, entry in ALGORITHMS.entries.items():
        for flag in entry.flags:
            run.add_argument(flag.name, metavar=flag.metavar, help=f"{flag.help} (--algo {name})")
    run.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="section.key=value"
    )
    _monitoring_flags(run)


def _other_parsers(commands: argparse._SubParsersAction[Any]) -> None:
    ev = commands.add_parser(
        "evaluate", help="play a run's champion (or a baseline) on fresh episodes"
    )
    ev.add_argument("name", nargs="?", help="run name, or the path of its directory")
    ev.add_argument(
        "--policy", help="instead of a run: a named baseline (basic) or a policy file (.npz)"
    )
    ev.add_argument("--env", help="env id (default: the run's env)")
    ev.add_argument("--episodes", type=int, default=100)
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    _env_module_flag(ev)
    ev.add_argument("--dir", default="populations", help="populations directory")

    export = commands.add_parser(
        "export",
        help="write a run's champion as one policy file that runs with numpy alone",
        description="Write the champion as one .npz (network, head, action bounds, observation "
        "filter, env id), loaded with evolve.load_policy(FILE), which needs numpy only.",
    )
    export.add_argument("name", metavar="NAME", help="run name, or the path of its directory")
    export.add_argument(
        "--out",
        metavar="FILE",
        help="policy file: .npz, or .onnx for an MLP (the [onnx] extra); default NAME.npz",
    )
    _env_module_flag(export)
    export.add_argument("--dir", default="populations", help="populations directory")

    resume = commands.add_parser("resume", help="continue a saved run from its newest checkpoint")
    resume.add_argument("name", help="run name, or the path of its directory")
    resume.add_argument("--generations", type=int, help="continue until generation TOTAL")
    resume.add_argument("--workers", type=int)
    resume.add_argument("--backend", choices=BACKENDS)
    resume.add_argument("--ray-address", metavar="HOST:PORT", help="join this Ray cluster")
    _env_module_flag(resume)
    resume.add_argument("--dir", default="populations", help="populations directory")
    _monitoring_flags(resume)

    listing = commands.add_parser("list", help="the runs in a populations directory")
    listing.add_argument("--dir", default="populations", help="populations directory")
    listing.add_argument("--json", action="store_true", help="print one JSON array")

    cmp = commands.add_parser("compare", help="evolution vs gradients on the same env-step budget")
    cmp.add_argument(
        "source", nargs="?", help="preset or CONFIG.toml every run starts from (default: cartpole)"
    )
    cmp.add_argument("--env", help="Gymnasium env id, or module:Id (default: the source's)")
    default_algos = ",".join(n for n, e in ALGORITHMS.entries.items() if e.compare)
    cmp.add_argument(
        "--algos", default=default_algos, help=f"comma-separated (default {default_algos})"
    )
    cmp.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 per algorithm")
    cmp.add_argument("--max-env-steps", type=int, default=1_500_000, help="training budget per run")
    cmp.add_argument("--workers", type=int, default=0, help="runs at a time (0: one per core)")
    cmp.add_argument("--out", help="figure (default plots/compare-ENV.png)")
    cmp.add_argument("--dir", default="populations", help="populations directory")
    cmp.add_argument("--json", action="store_true", help="print the table as JSON")
    _progress_flags(cmp)


def _plot_parsers(commands: argparse._SubParsersAction[Any]) -> None:
    plot = commands.add_parser(
        "plot",
        help="fitness curves of runs, to PNG, SVG or PDF",
        description="Best so far, mean and median fitness per generation of one run, in the "
        "population's range; several runs overlaid (a panel each past 4); or, with --aggregate, "
        "the median and range across seeds. Works on runs in progress. "
        "An algorithm may draw figures of its own for one of its runs (e.g. NEAT's --species).",
    )
    plot.add_argument(
        "names", nargs="+", metavar="NAME", help="run names, or the paths of their directories"
    )
    plot.add_argument(
        "--x",
        choices=("generation", "env_steps", "seconds"),
        help="the x axis (default: generation)",
    )
    plot.add_argument(
        "--aggregate",
        action="store_true",
        help="one curve (median across seeds, lowest-to-highest band) per group of runs "
        "differing only in seed",
    )
    own = plot.add_mutually_exclusive_group()
    for name, entry in ALGORITHMS.entries.items():
        for figure in entry.plots:
            own.add_argument(
                f"--{figure.flag}",
                action="store_true",
                help=f"{name} runs: {figure.help} (default plots/NAME-{figure.flag}.png)",
            )
    plot.add_argument(
        "--out", metavar="FILE", help="output file: .png, .svg or .pdf (default: plots/NAME.png)"
    )
    plot.add_argument("--dir", default="populations", help="populations directory")

    rep = commands.add_parser(
        "replay",
        help="the champion playing one episode, as an animated GIF",
        description="Render the champion's greedy play of one episode headless to a GIF.",
    )
    rep.add_argument("name", metavar="NAME", help="run name, or the path of its directory")
    rep.add_argument("--out", metavar="FILE.gif", help="output GIF (default: plots/NAME.gif)")
    rep.add_argument(
        "--seed", type=int, default=0, metavar="N", help="episode seed, as for evaluate (default 0)"
    )
    rep.add_argument(
        "--fps", type=float, metavar="N", help="frames per second (default: the env's own)"
    )
    _env_module_flag(rep)
    rep.add_argument("--dir", default="populations", help="populations directory")


def parser() -> argparse.ArgumentParser:
    """The whole `evolve` parser."""
    top = _Parser(prog="evolve", description="Neuroevolution of policies for Gymnasium envs.")
    top.add_argument("--version", action="version", version=f"evolve {__version__}")
    commands = top.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _run_parser(commands)
    _other_parsers(commands)
    _plot_parsers(commands)
    return top
