"""Small helpers shared by the benchmarks: evolve configs, statistics, the machine line, tables.

Rates are reported as the best of the interleaved repeats, with the median beside it. On this
project's machine (a shared VM) the host slows everything by up to 1.5x for seconds at a time;
the fastest repeat is the one that phase spared, and every contender gets the same statistic.
"""

import argparse
import contextlib
import os
import platform
import statistics
from collections.abc import Sequence

import numpy as np

from evolve import api, config
from evolve.config import Config
from evolve.core import selected
from evolve.core.machine import numpy_avx512, record
from evolve.evaluation import Evaluator, Setup
from evolve.policies.mlp import MLPLayout
from evolve.policies.vectors import ParameterVectors


def add_set_argument(parser: argparse.ArgumentParser) -> None:
    """`--set SECTION.KEY=VALUE`, repeatable: evolve config overrides, as on the CLI."""
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="evolve config (--set)"
    )


def add_evolve_arguments(parser: argparse.ArgumentParser) -> None:
    """The evolve-side options the peer benchmarks share: config overrides and chunkings to time."""
    add_set_argument(parser)
    parser.add_argument(
        "--chunks",
        type=int,
        nargs="*",
        default=[1, 4],
        metavar="N",
        help="chunks_per_worker values to measure besides the configured one (default: 1 4)",
    )


def evolve_config(preset: str | None, assignments: Sequence[str]) -> Config:
    """A resolved config: a preset (None: the default, cartpole), then `--set SECTION.KEY=VALUE`."""
    sources = api.load_source(preset)
    for text in assignments:
        sources.apply(text)
    return api.config_from_sources(sources)


def process_evaluators(
    stack: contextlib.ExitStack[bool | None], cfg: Config, workers: int, chunkings: Sequence[int]
) -> dict[int, Evaluator]:
    """An evaluator of `cfg` on a process pool of `workers` per `chunks_per_worker`, in `stack`."""
    return {
        c: stack.enter_context(
            api.open_evaluator(cfg, backend="process", workers=workers, chunks_per_worker=c)
        )
        for c in chunkings
    }


def worker_setup(cfg: Config) -> Setup:
    """What each worker of a run of `cfg` builds, for the benchmarks that drive the internals."""
    return selected.setup_for(*config.resolve(cfg))


def mlp_layout(setup: Setup) -> MLPLayout:
    """The MLP of a setup whose candidates are parameter vectors (the GA's)."""
    representation = setup.representation
    if not isinstance(representation, ParameterVectors):
        raise TypeError(f"not MLP parameter vectors: {representation!r}")
    return representation.layout


def median(values: Sequence[float]) -> float:
    """The median of some repeats."""
    return float(statistics.median(values))


def best(rates: Sequence[float]) -> float:
    """The fastest of some repeated rates: the repeat least slowed by other work."""
    return float(max(rates))


def machine() -> str:
    """One line naming the CPU, whether numpy runs AVX-512 kernels, numpy and its BLAS kernel.

    The fields are `evolve.core.machine.record()`'s, the ones a checkpoint records.
    """
    made_on = record()
    avx512 = "with" if numpy_avx512(made_on["numpy_cpu_features"]) else "without"
    coretype = os.environ.get("OPENBLAS_CORETYPE")
    forced = f", OPENBLAS_CORETYPE={coretype}" if coretype else ""
    return (
        f"{made_on['cpu']}, {os.cpu_count()} cores, numpy kernels {avx512} AVX-512; "
        f"Python {platform.python_version()}, numpy {np.__version__}, {made_on['blas']}{forced}"
    )


def load() -> str:
    """The 1-minute load average (other work on this machine skews what is measured)."""
    return f"load average {os.getloadavg()[0]:.2f}"


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A plain-text table: the first column left-aligned, the others right-aligned."""
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    lines = []
    for r in [header, *rows]:
        cells = [str(r[0]).ljust(widths[0])]
        cells += [str(c).rjust(w) for c, w in zip(r[1:], widths[1:], strict=True)]
        lines.append("  ".join(cells).rstrip())
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def rate(value: float) -> str:
    """Steps per second, readable."""
    if value >= 1e6:
        return f"{value / 1e6:.2f}M"
    return f"{value / 1e3:.0f}k"
