"""Time to save and to load a GA checkpoint of 1,000 individuals x 10,000 parameters.

python benchmarks/checkpoint_io.py            # 1,000 x 10,000, 5 repeats
python benchmarks/checkpoint_io.py --smoke    # tiny, for CI
"""

import argparse
import math
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from evolve import api
from evolve.algorithms.ga import GeneticAlgorithm
from evolve.core import checkpoint, seeding
from evolve.policies.heads import CategoricalHead
from evolve.policies.mlp import MLPLayout
from evolve.policies.vectors import ParameterVectors


def linear_layout(n_params: int) -> MLPLayout:
    """A one-layer MLP of exactly `n_params` parameters (k - 1 inputs, k outputs, k * k = n)."""
    k = math.isqrt(n_params)
    if k * k != n_params:
        raise SystemExit(f"--params {n_params}: must be a perfect square")
    return MLPLayout((k - 1, k), "tanh", CategoricalHead(k))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pop-size", type=int, default=1000)
    parser.add_argument("--params", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--smoke", action="store_true", help="tiny budget (CI)")
    args = parser.parse_args()
    if args.smoke:
        args.pop_size, args.params, args.repeats = 10, 100, 1
    settings = api.make_config("cartpole", {"ga.pop_size": args.pop_size}).section("ga")
    rng = seeding.algorithm_generator(0)
    vectors = ParameterVectors(linear_layout(args.params))
    algo = GeneticAlgorithm(settings, vectors, rng)
    champion = {"params": algo.population[0].copy()}
    progress = checkpoint.SessionState(
        generation=1, champion=champion, champion_fitness=1.0, champion_generation=0
    )
    saves, loads = [], []
    with tempfile.TemporaryDirectory(dir=".") as tmp:
        run_dir = Path(tmp)
        for _ in range(args.repeats):
            start = time.perf_counter()
            path = checkpoint.save(
                run_dir, progress, algo, keep=1, config={}, verdicts=checkpoint.Verdicts()
            )
            saves.append(time.perf_counter() - start)
            other = GeneticAlgorithm(settings, vectors, rng)
            start = time.perf_counter()
            checkpoint.restore_latest(run_dir, other, config={})
            loads.append(time.perf_counter() - start)
            assert np.array_equal(other.population, algo.population)
        size = path.stat().st_size
    print(f"checkpoint of {args.pop_size} x {args.params} parameters: {size / 1e6:.1f} MB")
    print(f"{'':6} {'median s':>9} {'min s':>7}")
    for name, times in (("save", saves), ("load", loads)):
        print(f"{name:6} {statistics.median(times):9.3f} {min(times):7.3f}")


if __name__ == "__main__":
    main()
