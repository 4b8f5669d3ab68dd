"""Evaluation throughput on Ray vs the process backend, on the same machine and the same work.

The built-in CartPole-v1 GA preset (`--pop-size` x `--episodes`, learning as it goes) is evaluated
for `--generations` generations on the process pool and on a private local Ray with the same number
of workers, generation by generation in turn (both pools stay up), so that both backends play
exactly the same candidates and episodes; their results are checked to be identical. The table
gives each backend's start-up time (pool or Ray start and the workers' envs), the env steps played,
the evaluation wall time summed over the generations and the steps/s; the last column is the
throughput relative to the process backend.

    python benchmarks/ray_throughput.py             # pop 150 x 5 episodes, 2 workers, 10 generations
    python benchmarks/ray_throughput.py --smoke     # tiny, for CI
"""

import argparse
import importlib.util
import time

import numpy as np
from support.measure import evolve_config, load, machine, rate, table

from evolve import api
from evolve.core import seeding
from evolve.core.algorithm import Algorithm
from evolve.evaluation import Evaluator


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pop-size", type=int, default=150)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--generations", type=int, default=10)
    parser.add_argument("--smoke", action="store_true", help="tiny budget (CI)")
    args = parser.parse_args()
    if args.smoke:
        args.pop_size, args.episodes, args.generations = 10, 2, 2
    cfg = evolve_config("cartpole", [f"ga.pop_size={args.pop_size}"])
    print(
        f"CartPole-v1 GA: population {args.pop_size} x {args.episodes} episodes, "
        f"{args.workers} workers, {args.generations} generations"
    )
    print(f"{machine()}; {load()}")
    backends = ["process"] + (["ray"] if importlib.util.find_spec("ray") else [])
    evaluators: dict[str, Evaluator] = {}
    startup: dict[str, float] = {}
    algo: Algorithm | None = None
    try:
        for backend in backends:  # the process pool forks first, before Ray starts any thread
            start = time.perf_counter()
            evaluator = api.open_evaluator(cfg, backend=backend, workers=args.workers)
            evaluators[backend] = evaluator
            if algo is None:  # the GA's initial population: well under a millisecond
                algo = api.new_algorithm(cfg, evaluator)
            evaluator.evaluate(algo.ask()[:2], [0])  # every worker has built its envs
            startup[backend] = time.perf_counter() - start
        assert algo is not None
        steps = dict.fromkeys(backends, 0)
        seconds = dict.fromkeys(backends, 0.0)
        for generation in range(args.generations):
            seeds = seeding.training_episode_seeds(0, generation, args.episodes)
            candidates = algo.ask()
            fitness = {}
            for backend in backends:
                begin = time.perf_counter()
                result = evaluators[backend].evaluate(candidates, seeds)
                seconds[backend] += time.perf_counter() - begin
                steps[backend] += result.env_steps
                fitness[backend] = result.fitness
            if "ray" in fitness:
                assert np.array_equal(fitness["ray"], fitness["process"], equal_nan=True)
            algo.tell(fitness["process"])
    finally:
        for evaluator in evaluators.values():
            evaluator.close()
    names = {"process": "process pool", "ray": "Ray (private, local)"}
    rows = [
        [
            names[b],
            f"{startup[b]:.2f}",
            f"{steps[b]:,}",
            f"{seconds[b]:.2f}",
            rate(steps[b] / seconds[b]),
            f"{seconds['process'] / seconds[b]:.2f}x",
        ]
        for b in backends
    ]
    header = ["backend", "start-up s", "env steps", "eval s", "steps/s", "vs process"]
    print(table(header, rows))
    if "ray" not in backends:
        print("Ray is not installed (pip install '.[ray]'): its row is missing")
    else:
        print("results identical on both backends: yes")


if __name__ == "__main__":
    main()
