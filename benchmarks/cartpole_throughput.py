"""CartPole-v1 evaluation throughput: evolve against neat-python, a naive loop and its own limit.

All on this machine, in this one invocation, population 150 x 5 episodes on 2 worker processes:

- evolve: the built-in `cartpole` preset's GA on evolve's process pool. Generation 0 is the random
  initial population (most episodes short); the steady state is the population after
  `--generations` generations of learning (most episodes at the 500-step limit). Measured with
  the configured `evaluation.chunks_per_worker` and with each of `--chunks` (default: 1 and 4).
- neat-python: a typical run (`benchmarks/support/neat_cartpole.py`): `neat.Population`,
  `ParallelEvaluator(2, eval_genome)`, `FeedForwardNetwork.create` + `activate` on 5 gymnasium
  episodes per genome; its generation 0 and its population after `--generations` generations.
- naive: evolve's two populations again, one `gym.make` env and a per-step numpy forward pass per
  individual, mapped over a `multiprocessing.Pool(2)`.
- limit: the same lockstep dynamics evolve steps (`evolve.envs.dynamics`) with random actions
  and nothing else (no policy, no rollout), every slot live, at the same number of episodes
  (population x episodes = 750): 750 in one process (1 core), and 2 processes of 375 (2 cores).
  What an evaluation would reach if the policy and the bookkeeping cost nothing.
- end to end: a whole `evolve run` of the preset for `--generations` generations (target inf, so
  that it runs them all) on 2 workers, with its held-out evaluations, history, champion and
  checkpoints, start to exit, against the evaluation-only rate of the same generations (the same
  GA from the same seed, only its `evaluate` calls timed): the framework's cost in a real run.

Only evaluation is timed (the algorithms' own work between generations is not), but for the end
to end row. Every measurement is repeated `--repeats` times, interleaved; the table gives the
median repeat of each, and the last line the ratios from the best repeats.

    python benchmarks/cartpole_throughput.py            # 20 generations, 9 repeats (~1 min)
    python benchmarks/cartpole_throughput.py --smoke    # tiny, for CI
    python benchmarks/cartpole_throughput.py --chunks 1 2   # chunkings besides the default
"""

import argparse
import contextlib
import functools
import math
import multiprocessing
import random
import tempfile
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import neat
import numpy as np
from support import neat_cartpole
from support.measure import (
    add_evolve_arguments,
    best,
    evolve_config,
    load,
    machine,
    median,
    mlp_layout,
    process_evaluators,
    rate,
    table,
    worker_setup,
)

from evolve import api, envs
from evolve.core import seeding
from evolve.envs.lockstep import open_lockstep

# --- the naive baseline: one individual at a time, one step at a time -------------------------

_naive_sizes: tuple[int, ...] = ()
_naive_steps = 500


def _naive_init(sizes: tuple[int, ...], max_steps: int) -> None:
    global _naive_sizes, _naive_steps
    _naive_sizes, _naive_steps = sizes, max_steps


def _naive_individual(flat: np.ndarray, seeds: Sequence[int]) -> tuple[float, int]:
    """Mean return and env steps of one MLP individual (tanh hidden layers, sigmoid-unit head)."""
    layers, offset = [], 0
    for i, o in zip(_naive_sizes[:-1], _naive_sizes[1:], strict=True):
        w = flat[offset : offset + i * o].reshape(i, o)
        b = flat[offset + i * o : offset + i * o + o]
        layers.append((w, b))
        offset += i * o + o
    env = gym.make("CartPole-v1", max_episode_steps=_naive_steps)
    total, steps = 0.0, 0
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        done = False
        while not done:
            h = obs
            for k, (w, b) in enumerate(layers):
                h = h @ w + b
                if k < len(layers) - 1:
                    h = np.tanh(h)
            obs, reward, terminated, truncated, _ = env.step(0 if h[0] >= 0 else 1)
            total += float(reward)
            steps += 1
            done = terminated or truncated
    env.close()
    return total / len(seeds), steps


def _naive_task(args: tuple[np.ndarray, list[int]]) -> tuple[float, int]:
    return _naive_individual(*args)


# --- the limit: evolve's CartPole dynamics alone -------------------------------------------------

_limit: Any = None
_limit_actions: list[np.ndarray] = []


def _limit_init(n_envs: int, max_steps: int) -> None:
    global _limit, _limit_actions
    _limit = open_lockstep(envs.describe("CartPole-v1"), max_steps, use_vector_env=True)
    rng = np.random.default_rng(0)
    _limit_actions = [rng.integers(0, 2, size=n_envs) for _ in range(64)]


def _limit_steps(steps: int) -> float:
    """Step every slot `steps` times with random actions, none dropped; the seconds it took."""
    n = len(_limit_actions[0])
    start = time.perf_counter()
    _limit.reset(list(range(n)))
    step, actions = _limit.step, _limit_actions
    for t in range(steps):
        step(actions[t % 64])
    return time.perf_counter() - start


def _limit_pool_task(steps: int) -> float:
    return _limit_steps(steps)


# --- measurements -------------------------------------------------------------------------------


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pop-size", type=int, default=150)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--generations", type=int, default=20, help="of learning, to steady state")
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--limit-steps", type=int, default=500, help="steps per limit timing")
    add_evolve_arguments(parser)
    parser.add_argument("--smoke", action="store_true", help="tiny budget (CI)")
    args = parser.parse_args()
    if args.smoke:
        args.pop_size, args.generations, args.repeats, args.limit_steps = 10, 1, 1, 20
    workers, episodes = args.workers, args.episodes
    n_envs = args.pop_size * episodes

    cfg = evolve_config(
        "cartpole",
        [f"ga.pop_size={args.pop_size}", f"evaluation.episodes={episodes}", *args.set],
    )
    layout = mlp_layout(worker_setup(cfg))  # for the naive loop, whose pool forks first
    max_steps = cfg.env.max_episode_steps
    neat_config = neat_cartpole.make_config(args.pop_size)
    random.seed(0)  # neat-python draws from the global `random`
    neat_population = neat.Population(neat_config)
    if episodes != neat_cartpole.EPISODES:
        raise SystemExit(f"the neat-python baseline plays {neat_cartpole.EPISODES} episodes")

    ctx = multiprocessing.get_context("fork")
    naive_pool = ctx.Pool(workers, _naive_init, (layout.sizes, max_steps))
    limit_pool = ctx.Pool(workers, _limit_init, (n_envs // workers, max_steps))
    chunkings = list(dict.fromkeys([cfg.evaluation.chunks_per_worker, *args.chunks]))
    load_before = load()
    with contextlib.ExitStack() as stack:
        evaluators = process_evaluators(stack, cfg, workers, chunkings)
        neat_evaluator = stack.enter_context(
            neat.ParallelEvaluator(workers, neat_cartpole.eval_genome)
        )
        algo = api.new_algorithm(cfg, evaluators[chunkings[0]])
        for evaluator in evaluators.values():
            evaluator.evaluate(algo.ask()[:2], [0])  # start the workers before timing
        evaluator = evaluators[chunkings[0]]

        # Learning: evolve's GA and neat-python's run `--generations` generations (not timed).
        evolve_gen0 = algo.ask().copy()
        neat_gen0 = list(neat_population.population.items())
        for generation in range(args.generations):
            seeds = seeding.training_episode_seeds(0, generation, episodes)
            algo.tell(evaluator.evaluate(algo.ask(), seeds).fitness)
        neat_population.run(neat_evaluator.evaluate, args.generations)
        evolve_steady = algo.ask().copy()
        neat_steady = list(neat_population.population.items())
        gen0_seeds = seeding.training_episode_seeds(0, 0, episodes)
        steady_seeds = seeding.training_episode_seeds(0, args.generations, episodes)

        def evolve_rate(chunks: int, params: np.ndarray, seeds: list[int]) -> tuple[float, int]:
            start = time.perf_counter()
            steps = evaluators[chunks].evaluate(params, seeds).env_steps
            return steps / (time.perf_counter() - start), steps

        def neat_rate(genomes: list[tuple[int, Any]]) -> tuple[float, int]:
            start = time.perf_counter()
            neat_evaluator.evaluate(genomes, neat_config)
            elapsed = time.perf_counter() - start
            steps = round(episodes * sum(g.fitness for _, g in genomes))  # reward 1 per step
            return steps / elapsed, steps

        def naive_rate(params: np.ndarray, seeds: list[int]) -> tuple[float, int]:
            start = time.perf_counter()
            out = naive_pool.map(_naive_task, [(p, seeds) for p in params])
            return sum(s for _, s in out) / (time.perf_counter() - start), sum(s for _, s in out)

        def limit_one_core() -> tuple[float, int]:
            seconds = _limit_steps(args.limit_steps)
            return n_envs * args.limit_steps / seconds, n_envs * args.limit_steps

        def limit_cores() -> tuple[float, int]:
            start = time.perf_counter()
            limit_pool.map(_limit_pool_task, [args.limit_steps] * workers, chunksize=1)
            steps = (n_envs // workers) * workers * args.limit_steps
            return steps / (time.perf_counter() - start), steps

        def evaluation_only() -> tuple[float, int]:
            ga, seconds, steps = api.new_algorithm(cfg, evaluator), 0.0, 0
            for generation in range(args.generations):
                seeds = seeding.training_episode_seeds(cfg.run.seed, generation, episodes)
                start = time.perf_counter()
                result = evaluator.evaluate(ga.ask(), seeds)
                seconds += time.perf_counter() - start
                steps += result.env_steps
                ga.tell(result.fitness)
            return steps / seconds, steps

        def end_to_end() -> tuple[float, int]:
            with tempfile.TemporaryDirectory() as directory:
                start = time.perf_counter()
                outcome = api.run(run_cfg, directory=directory).outcome
                if outcome is None:
                    raise RuntimeError("the run has no outcome")
                return outcome.env_steps / (time.perf_counter() - start), outcome.env_steps

        run_cfg = cfg.replace("run", generations=args.generations, target=math.inf)
        run_cfg = run_cfg.replace("evaluation", workers=workers)
        _limit_init(n_envs, max_steps)
        measures: dict[str, Callable[[], tuple[float, int]]] = {}
        for c in chunkings:
            measures[f"evolve {c} steady"] = functools.partial(
                evolve_rate, c, evolve_steady, steady_seeds
            )
            measures[f"evolve {c} gen0"] = functools.partial(
                evolve_rate, c, evolve_gen0, gen0_seeds
            )
        measures |= {
            "neat steady": lambda: neat_rate(neat_steady),
            "neat gen0": lambda: neat_rate(neat_gen0),
            "naive steady": lambda: naive_rate(evolve_steady, steady_seeds),
            "naive gen0": lambda: naive_rate(evolve_gen0, gen0_seeds),
            "limit 1": limit_one_core,
            "limit 2": limit_cores,
            "evaluation only": evaluation_only,
            "end to end": end_to_end,
        }
        limit_cores()  # start the limit pool's workers
        rates: dict[str, list[float]] = {name: [] for name in measures}
        steps: dict[str, int] = {}
        for _ in range(args.repeats):
            for name, measure in measures.items():
                value, steps[name] = measure()
                rates[name].append(value)
    naive_pool.terminate()
    limit_pool.terminate()
    r = {name: median(values) for name, values in rates.items()}
    b = {name: best(values) for name, values in rates.items()}

    print(
        f"CartPole-v1 evaluation, population {args.pop_size} x {episodes} episodes, "
        f"{workers} workers; steady state after {args.generations} generations; "
        f"env steps/s, median of {args.repeats} (interleaved)"
    )
    print(f"{machine()}; {load_before} before, {load()} after")

    def ratio(a: str, b: str, percent: bool = False) -> str:
        value = r[a] / r[b]
        return f"{value:.0%}" if percent else f"{value:.1f}x"

    def goal(a: str, b: str, target: float, percent: bool = False) -> str:
        met = "met" if r[a] / r[b] >= target else "MISSED"
        return f">= {target:.0%} {met}" if percent else f">= {target:g}x {met}"

    def named(c: int) -> str:
        default = " (default)" if c == cfg.evaluation.chunks_per_worker else ""
        return f"evolve, chunks_per_worker={c}{default}"

    rows = [
        [named(c), rate(r[f"evolve {c} steady"]), rate(r[f"evolve {c} gen0"]), ""]
        for c in chunkings
    ]
    rows += [
        [
            f"neat-python ParallelEvaluator({workers})",
            rate(r["neat steady"]),
            rate(r["neat gen0"]),
            "",
        ],
        [
            f"naive gym.make loop, Pool({workers})",
            rate(r["naive steady"]),
            rate(r["naive gen0"]),
            "",
        ],
        [f"limit: the dynamics alone, {n_envs} episodes, 1 core", rate(r["limit 1"]), "", ""],
        [
            f"limit: the dynamics alone, {workers} x {n_envs // workers} episodes, {workers} cores",
            rate(r["limit 2"]),
            "",
            "",
        ],
        [
            f"evolve run, {args.generations} generations, start to exit",
            rate(r["end to end"]),
            "",
            "",
        ],
        [
            f"the same {args.generations} generations, evaluation only",
            rate(r["evaluation only"]),
            "",
            "",
        ],
        [
            "evolve run / evaluation only",
            ratio("end to end", "evaluation only", True),
            "",
            goal("end to end", "evaluation only", 0.8, True),
        ],
    ]
    for c in chunkings:
        e_steady, e_gen0 = f"evolve {c} steady", f"evolve {c} gen0"
        rows += [
            [
                f"chunks_per_worker={c}: evolve / neat-python",
                ratio(e_steady, "neat steady"),
                ratio(e_gen0, "neat gen0"),
                f"{goal(e_steady, 'neat steady', 50)}; gen 0 {goal(e_gen0, 'neat gen0', 10)}",
            ],
            [
                f"chunks_per_worker={c}: evolve / the limit, {workers} cores",
                ratio(e_steady, "limit 2", True),
                "",
                "",
            ],
            [
                f"chunks_per_worker={c}: evolve / naive loop",
                ratio(e_steady, "naive steady"),
                ratio(e_gen0, "naive gen0"),
                "",
            ],
        ]
    c = chunkings[0]
    rows.append(
        [
            "env steps per evaluation: evolve, neat-python",
            f"{steps[f'evolve {c} steady']:,}, {steps['neat steady']:,}",
            f"{steps[f'evolve {c} gen0']:,}, {steps['neat gen0']:,}",
            "",
        ]
    )
    print(table(["env steps/s", "steady state", "generation 0", "target"], rows))
    c = chunkings[0]
    print(
        f"from the best repeats instead, chunks_per_worker={c}: steady state "
        f"{b[f'evolve {c} steady'] / b['neat steady']:.1f}x neat-python and "
        f"{b[f'evolve {c} steady'] / b['limit 2']:.0%} of the limit; generation 0 "
        f"{b[f'evolve {c} gen0'] / b['neat gen0']:.1f}x; a run "
        f"{b['end to end'] / b['evaluation only']:.0%} of evaluation only"
    )


if __name__ == "__main__":
    main()
