"""evolve's CMA-ES against pycma: evaluations to a target on the usual test functions.

For each case (`support/cma_reference.py`: function, dimension, population, step size, target),
both start from zeros with the same step size and population, pycma with its defaults (active
CMA included) and its stops disabled, on `--seeds` seeds each. The table gives the evaluations
until a candidate reaches the target, median and worst over the seeds and how many solved within
the budget, for evolve (`cma-es.active = true`, the default), pycma, and evolve without the active
update; `ratio` is evolve's median over pycma's (goal: at most 1.15). Cases marked `sep` are the
diagonal variants (evolve's sep-CMA-ES, pycma's `CMA_diagonal`).

    python benchmarks/cma_vs_pycma.py            # every case, 5 seeds
    python benchmarks/cma_vs_pycma.py --smoke    # two small cases, 2 seeds, for CI
"""

import argparse
import math
import time

import numpy as np
from support.cma_reference import Case, evolve_evals, pycma_evals
from support.measure import load, machine, table

# (function, n, sigma, target, budget, lambda (0: the default), covariance)
CASES = [
    *(Case("sphere", n, 0.5, 1e-8, 100_000) for n in (10, 40)),
    *(
        Case(f, n, 0.5, 1e-8, 1_000_000)
        for f in ("ellipsoid", "cigar", "discus")
        for n in (10, 20, 40)
    ),
    *(Case("rosenbrock", n, 0.5, 1e-8, 1_000_000) for n in (10, 20)),
    Case("rastrigin", 10, 2.0, 1e-5, 400_000, pop_size=400),
    Case("ackley", 10, 2.0, 1e-6, 100_000, pop_size=20),
    *(Case("ackley", n, 2.0, 1e-6, 200_000) for n in (20, 40)),
    *(Case("schwefel", n, 200.0, 150.0 * n, 400_000, pop_size=10 * n) for n in (10, 20)),
    Case("sphere", 40, 0.5, 1e-8, 100_000, covariance="diagonal"),
    Case("rosenbrock", 5, 0.5, 1e-3, 100_000, covariance="diagonal"),
    *(Case("axis_ellipsoid", n, 0.5, 1e-8, 400_000, covariance="diagonal") for n in (10, 40)),
    Case("ackley", 20, 2.0, 1e-6, 200_000, covariance="diagonal"),
    Case("rastrigin", 10, 2.0, 1e-5, 400_000, pop_size=400, covariance="diagonal"),
]
SMOKE = [Case("sphere", 10, 0.5, 1e-8, 20_000), Case("discus", 10, 0.5, 1e-8, 50_000)]


def summary(evals: list[float]) -> list[str]:
    """Median, worst (over the solved seeds), and how many seeds solved."""
    solved = [e for e in evals if math.isfinite(e)]
    median = np.median(evals)
    return [
        f"{median:.0f}" if math.isfinite(median) else "-",
        f"{max(solved):.0f}" if solved else "-",
        f"{len(solved)}/{len(evals)}",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--only", default="", help="cases whose label contains this")
    parser.add_argument("--smoke", action="store_true", help="two small cases, 2 seeds (CI)")
    args = parser.parse_args()
    cases, seeds = (SMOKE, 2) if args.smoke else (CASES, args.seeds)
    print(machine())
    print(f"{load()} at the start")
    rows, start = [], time.perf_counter()
    for case in (c for c in cases if args.only in c.label()):
        ours = [evolve_evals(case, seed) for seed in range(seeds)]
        passive = [evolve_evals(case, seed, active=False) for seed in range(seeds)]
        reference = [pycma_evals(case, seed) for seed in range(seeds)]
        ratio = np.median(ours) / np.median(reference)
        rows.append(
            [
                case.label(),
                f"{case.lam()}",
                f"{case.target:g}",
                *summary(ours),
                *summary(reference),
                f"{ratio:.2f}" if math.isfinite(ratio) else "-",
                summary(passive)[0],
                summary(passive)[2],
            ]
        )
        print("  " + "  ".join(rows[-1]), flush=True)  # as it goes: the table comes at the end
    header = ["case", "lambda", "target", "evolve", "worst", "solved", "pycma", "worst"]
    header += ["solved", "ratio", "no active", "solved"]
    print(table(header, rows))
    print(f"{seeds} seeds; {time.perf_counter() - start:.0f} s; {load()} at the end")


if __name__ == "__main__":
    main()
