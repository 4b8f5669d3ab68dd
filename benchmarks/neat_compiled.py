"""Compiled NEAT against neat-python's own evaluation, on the same genomes and the same episodes.

A typical neat-python CartPole-v1 run (`benchmarks/support/neat_cartpole.py`: population 150,
`ParallelEvaluator(2)`, 5 episodes per genome) evolves for `--generations` generations (not
timed); its population is then evaluated, `--repeats` times each, interleaved, both ways on the
same 5 episode seeds:

- neat-python: `ParallelEvaluator(2, eval_genome)`, i.e. `FeedForwardNetwork.create` + `activate`
  per step, in 2 processes;
- evolve: the genomes compiled (`evolve.algorithms.neat.genome.compile_genome`, in this process,
  timed) and played in lockstep by evolve's process pool with 2 workers (`NEATActor`,
  `rollout.play`, evolve's CartPole dynamics through `lockstep.open_lockstep`), arg-max of the
  2 outputs as in `eval_genome` (a `run.algorithm=neat` config: `neat_cartpole.evolve_assignments`).

Evolve is measured with the configured `evaluation.chunks_per_worker` and with each of `--chunks`
(default: 1 and 4). The table gives the best repeat's env steps/s (see `support.measure`) and
the ratio (target: >= 20x), from the best repeats and from the medians; the last line says how
many genomes got the same fitness both ways (the compiled networks agree with neat-python within
a few ulps, so an episode may rarely part ways at a knife-edge action).

    python benchmarks/neat_compiled.py            # 10 generations, 9 repeats
    python benchmarks/neat_compiled.py --smoke    # tiny, for CI
"""

import argparse
import contextlib
import random
import time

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
    process_evaluators,
    rate,
    table,
)

from evolve.algorithms.neat.genome import compile_genome


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pop-size", type=int, default=150)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--generations", type=int, default=10, help="of neat-python learning")
    parser.add_argument("--repeats", type=int, default=9)
    add_evolve_arguments(parser)
    parser.add_argument("--smoke", action="store_true", help="tiny budget (CI)")
    args = parser.parse_args()
    if args.smoke:
        args.pop_size, args.generations, args.repeats = 10, 1, 1
    workers, seeds = args.workers, list(neat_cartpole.SEEDS)
    neat_config = neat_cartpole.make_config(args.pop_size)
    random.seed(0)  # neat-python draws from the global `random`
    population = neat.Population(neat_config)

    cfg = evolve_config(
        None, ["env.id=CartPole-v1", *neat_cartpole.evolve_assignments(neat_config), *args.set]
    )
    chunkings = list(dict.fromkeys([cfg.evaluation.chunks_per_worker, *args.chunks]))
    neat_rates: list[float] = []
    evolve_rates: dict[int, list[float]] = {c: [] for c in chunkings}
    play_rates: dict[int, list[float]] = {c: [] for c in chunkings}
    same: dict[int, int] = {}
    load_before = load()
    with contextlib.ExitStack() as stack:
        neat_evaluator = stack.enter_context(
            neat.ParallelEvaluator(workers, neat_cartpole.eval_genome)
        )
        evaluators = process_evaluators(stack, cfg, workers, chunkings)
        population.run(neat_evaluator.evaluate, args.generations)
        genomes = list(population.population.items())
        for evaluator in evaluators.values():  # start the workers
            evaluator.evaluate([compile_genome(genomes[0][1], neat_config)], seeds[:1])
        for _ in range(args.repeats):
            start = time.perf_counter()
            neat_evaluator.evaluate(genomes, neat_config)
            elapsed = time.perf_counter() - start
            neat_fitness = np.array([g.fitness for _, g in genomes])
            neat_steps = round(len(seeds) * neat_fitness.sum())  # reward 1 per step
            neat_rates.append(neat_steps / elapsed)
            for c, evaluator in evaluators.items():
                start = time.perf_counter()
                compiled = [compile_genome(g, neat_config) for _, g in genomes]
                played = time.perf_counter()
                result = evaluator.evaluate(compiled, seeds)
                end = time.perf_counter()
                evolve_rates[c].append(result.env_steps / (end - start))
                play_rates[c].append(result.env_steps / (end - played))
                same[c] = int(np.sum(result.fitness == neat_fitness))
    nodes = [len(g.nodes) for _, g in genomes]
    links = [sum(c.enabled for c in g.connections.values()) for _, g in genomes]
    print(
        f"NEAT on CartPole-v1: {len(genomes)} neat-python genomes after {args.generations} "
        f"generations (median {median(nodes):.0f} nodes, {median(links):.0f} enabled links), "
        f"{len(seeds)} episodes each, {workers} workers; env steps/s, best of {args.repeats}"
    )
    print(f"{machine()}; {load_before} before, {load()} after")
    rows = [[f"neat-python ParallelEvaluator({workers})", rate(best(neat_rates)), "", "", ""]]
    for c in chunkings:
        ratio = best(evolve_rates[c]) / best(neat_rates)
        default = " (default)" if c == cfg.evaluation.chunks_per_worker else ""
        rows.append(
            [
                f"evolve compiled, chunks_per_worker={c}{default}",
                rate(best(evolve_rates[c])),
                rate(best(play_rates[c])),
                f"{ratio:.1f}x (>= 20x {'met' if ratio >= 20 else 'MISSED'})",
                f"{median(evolve_rates[c]) / median(neat_rates):.1f}x",
            ]
        )
    header = ["", "compile + play", "play only", "evolve / neat-python", "(medians)"]
    print(table(header, rows))
    agree = ", ".join(f"{same[c]} of {len(genomes)}" for c in chunkings)
    print(
        f"env steps per evaluation: {neat_steps:,}; genomes with equal fitness both ways: {agree}"
    )


if __name__ == "__main__":
    main()
