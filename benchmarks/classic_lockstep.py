"""Classic control in lockstep: evolve's own dynamics against the loop of sub-envs they replace.

For Acrobot-v1, MountainCar-v0, MountainCarContinuous-v0 and Pendulum-v1: the GA's random
initial population (the `cartpole` preset's GA and MLP, with the env swapped), population x
episodes on a process pool, evaluated with evolve's lockstep dynamics (`evaluation.vector_env =
true`, the default) and with the loop of gymnasium envs (`vector_env = false`), each with its own
default chunking. Both evaluate the same candidates on the same episodes and give identical
returns (checked here too). Only evaluation is timed; the repeats are interleaved and the table
gives their medians.

    python benchmarks/classic_lockstep.py              # 150 x 5 episodes, 2 workers, 3 repeats
    python benchmarks/classic_lockstep.py --smoke      # tiny, for CI
"""

import argparse
import contextlib
import time

import numpy as np
from support.measure import evolve_config, load, machine, median, rate, table

from evolve import api
from evolve.core import seeding
from evolve.evaluation import Evaluator

ENVS = ["Acrobot-v1", "MountainCar-v0", "MountainCarContinuous-v0", "Pendulum-v1"]
GOAL = 20.0


def timed(
    evaluator: Evaluator, candidates: np.ndarray, seeds: list[int]
) -> tuple[float, int, np.ndarray]:
    """Env steps/s of one evaluation, its env steps and its returns."""
    start = time.perf_counter()
    result = evaluator.evaluate(candidates, seeds)
    return result.env_steps / (time.perf_counter() - start), result.env_steps, result.returns


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="*", default=ENVS)
    parser.add_argument("--pop-size", type=int, default=150)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--smoke", action="store_true", help="tiny budget (CI)")
    args = parser.parse_args()
    if args.smoke:
        args.pop_size, args.episodes, args.repeats = 6, 1, 1
    load_before = load()
    rows = []
    for env_id in args.envs:
        settings = [f"env.id={env_id}", f"ga.pop_size={args.pop_size}"]
        settings.append(f"evaluation.episodes={args.episodes}")
        configs = {
            "lockstep": evolve_config("cartpole", settings),
            "loop": evolve_config("cartpole", [*settings, "evaluation.vector_env=false"]),
        }
        seeds = seeding.training_episode_seeds(0, 0, args.episodes)
        rates: dict[str, list[float]] = {name: [] for name in configs}
        steps, returns = {}, {}
        with contextlib.ExitStack() as stack:
            evaluators = {
                name: stack.enter_context(
                    api.open_evaluator(cfg, backend="process", workers=args.workers)
                )
                for name, cfg in configs.items()
            }
            candidates = api.new_algorithm(configs["lockstep"], evaluators["lockstep"]).ask()
            for evaluator in evaluators.values():
                evaluator.evaluate(candidates[:2], [0])  # start the workers before timing
            for _ in range(args.repeats):
                for name, evaluator in evaluators.items():
                    value, steps[name], returns[name] = timed(evaluator, candidates, seeds)
                    rates[name].append(value)
        same = np.array_equal(returns["lockstep"], returns["loop"])
        lockstep, loop = median(rates["lockstep"]), median(rates["loop"])
        met = "met" if lockstep / loop >= GOAL else "MISSED"
        rows.append(
            [
                env_id,
                f"{steps['lockstep']:,}",
                rate(loop),
                rate(lockstep),
                f"{lockstep / loop:.1f}x",
                f">= {GOAL:g}x {met}",
                "yes" if same else "NO",
            ]
        )
    print(
        f"Classic control, GA generation 0, population {args.pop_size} x {args.episodes} "
        f"episodes, {args.workers} workers; env steps/s, median of {args.repeats} (interleaved)"
    )
    print(f"{machine()}; {load_before} before, {load()} after")
    header = ["env", "env steps", "sub-env loop", "lockstep", "speed-up", "goal", "same returns"]
    print(table(header, rows))


if __name__ == "__main__":
    main()
