"""Framework overhead per generation: everything but evaluation, at population 150 and 1,000.

`evolve.core.session.Session` runs the built-in CartPole-v1 GA preset in a real run directory (run log,
`history.csv`, champion file, checkpoints every `run.checkpoint_every` generations, fsynced) with a
stub evaluator that returns precomputed fitness at once, so what is timed is ask, tell, statistics,
the champion, the history row and the checkpoint cadence. The table gives the median time per
generation (target at population 150: <= 5 ms), the mean (checkpoint generations included) and
the slowest generation.

    python benchmarks/framework_overhead.py            # 100 generations each
    python benchmarks/framework_overhead.py --smoke    # tiny, for CI
"""

import argparse
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from support.measure import evolve_config, load, machine, median, table, worker_setup

from evolve.core import logs, rundir
from evolve.core.history import Row
from evolve.core.session import Reporter, Session
from evolve.evaluation import Evaluation, PlayOptions, Setup
from evolve.evaluation.evaluator import Progress


class InstantEvaluator:
    """The `Evaluator` interface, answering every evaluation with precomputed returns."""

    def __init__(self, setup: Setup, pop_size: int, episodes: int, generations: int) -> None:
        self.setup = setup
        rng = np.random.default_rng(0)
        self._returns = [
            rng.integers(8, 500, size=(pop_size, episodes)).astype(np.float64)
            for _ in range(generations + 1)
        ]
        self._next = 0
        self.seconds = 0.0  # spent inside `evaluate`, subtracted from the generation times

    def evaluate(
        self,
        candidates: Any,
        seeds: Sequence[int],
        options: PlayOptions | None = None,
        label: str = "evaluation",
        progress: Progress | None = None,
    ) -> Evaluation:
        start = time.perf_counter()
        returns = self._returns[self._next % len(self._returns)][: len(candidates), : len(seeds)]
        self._next += 1
        failed = np.zeros(len(returns), dtype=bool)
        lengths = returns.astype(np.int64)
        sample_key = options.sample_key if options is not None else None
        result = Evaluation(returns.mean(axis=1), returns, lengths, failed, {}, [], sample_key)
        self.seconds += time.perf_counter() - start
        return result

    def kill(self) -> None:
        pass

    def close(self) -> None:
        pass


class Clock(Reporter):
    """Times each generation, from the end of the previous one, less the evaluator's time."""

    def __init__(self, evaluator: InstantEvaluator) -> None:
        self.evaluator = evaluator
        self.times: list[float] = []
        self._last = time.perf_counter()
        self._evaluated = 0.0

    def end_generation(self, row: Row) -> None:
        now = time.perf_counter()
        spent = self.evaluator.seconds - self._evaluated
        self.times.append(now - self._last - spent)
        self._last, self._evaluated = now, self.evaluator.seconds


def overhead(pop_size: int, generations: int, parent: Path) -> list[float]:
    """Seconds per generation of a stub-evaluated GA session at `pop_size`."""
    cfg = evolve_config(
        "cartpole",
        [f"ga.pop_size={pop_size}", f"run.generations={generations}", "run.target=inf"],
    )
    evaluator = InstantEvaluator(worker_setup(cfg), pop_size, cfg.evaluation.episodes, generations)
    run_dir = rundir.create(parent, f"overhead-{pop_size}", "overhead")
    clock = Clock(evaluator)
    with logs.run_log(run_dir):
        session = Session(cfg, run_dir, evaluator, (clock,))  # type: ignore[arg-type]
        clock._last = time.perf_counter()  # the initial checkpoint is written in `run`
        session.run()
    return clock.times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=100)
    parser.add_argument("--smoke", action="store_true", help="tiny budget (CI)")
    args = parser.parse_args()
    if args.smoke:
        args.generations = 6
    rows = []
    load_before = load()
    with tempfile.TemporaryDirectory(dir=".") as tmp:
        for pop_size in (150, 1000):
            times = overhead(pop_size, args.generations, Path(tmp))
            typical = median(times)
            target = ""
            if pop_size == 150:
                target = f"<= 5 ms {'met' if typical <= 5e-3 else 'MISSED'}"
            rows.append(
                [
                    f"{pop_size:,}",
                    f"{typical * 1e3:.2f}",
                    f"{float(np.mean(times)) * 1e3:.2f}",
                    f"{max(times) * 1e3:.2f}",
                    target,
                ]
            )
    print(
        f"Framework overhead per generation (CartPole-v1 GA preset, stub evaluator, "
        f"{args.generations} generations, checkpoint every 5)"
    )
    print(f"{machine()}; {load_before} before, {load()} after")
    header = ["population", "median ms", "mean ms", "max ms", "target (median)"]
    print(table(header, rows))


if __name__ == "__main__":
    main()
