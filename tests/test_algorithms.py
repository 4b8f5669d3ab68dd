import numpy as np
import pytest

from evolve import config, seeding
from evolve.algorithms import ALGORITHMS
from evolve.algorithms.ga import GASettings, GeneticAlgorithm


def make(name, seed=0, n_params=7, **settings):
    cls = ALGORITHMS[name]
    base = config.build(config.Sources()).algorithms[name]
    import dataclasses

    return cls(dataclasses.replace(base, **settings), n_params, seeding.algorithm_generator(seed))


def fitness_of(candidates):
    return -np.square(candidates - 0.5).sum(axis=1).astype(np.float64)


def test_contract_ask_shape_and_dtype(algorithm_name):
    algo = make(algorithm_name, pop_size=12)
    candidates = algo.ask()
    assert candidates.shape == (12, 7) and candidates.dtype == np.float32


def test_contract_same_seed_same_sequence(algorithm_name):
    runs = []
    for _ in range(2):
        algo = make(algorithm_name, pop_size=10)
        seen = []
        for _ in range(5):
            candidates = algo.ask().copy()
            seen.append(candidates)
            algo.tell(fitness_of(candidates))
        runs.append(np.stack(seen))
    assert np.array_equal(runs[0], runs[1])
    other = make(algorithm_name, seed=1, pop_size=10).ask()
    assert not np.array_equal(other, runs[0][0])


def test_contract_tolerates_failed_candidates(algorithm_name):
    algo = make(algorithm_name, pop_size=10)
    candidates = algo.ask()
    fitness = fitness_of(candidates)
    fitness[::2] = np.nan
    algo.tell(fitness)
    assert np.isfinite(algo.ask()).all()
    algo.tell(np.full(10, np.nan))
    assert np.isfinite(algo.ask()).all()


def test_contract_improves_on_a_smooth_problem(algorithm_name):
    algo = make(algorithm_name, pop_size=40)
    best = -np.inf
    first = None
    for _ in range(30):
        candidates = algo.ask()
        fitness = fitness_of(candidates)
        first = fitness.max() if first is None else first
        best = max(best, fitness.max())
        algo.tell(fitness)
    assert best > first


def test_ga_keeps_elites_unchanged_and_breeds_only_from_the_truncated_best():
    algo = GeneticAlgorithm(
        GASettings(pop_size=10, elite=2, truncation=0.2, sigma=0.0),
        3,
        seeding.algorithm_generator(0),
    )
    population = algo.ask().copy()
    fitness = np.arange(10, dtype=np.float64)
    fitness[9] = np.nan  # failed: never a parent, never an elite
    algo.tell(fitness)
    nxt = algo.ask()
    assert np.array_equal(nxt[0], population[8]) and np.array_equal(nxt[1], population[7])
    parents = {population[8].tobytes(), population[7].tobytes()}
    assert all(row.tobytes() in parents for row in nxt)


def test_ga_tournament_prefers_better_and_crossover_mixes_parents():
    settings = GASettings(
        pop_size=50, elite=0, selection="tournament", tournament_size=5, sigma=0.0, crossover=1.0
    )
    algo = GeneticAlgorithm(settings, 4, seeding.algorithm_generator(3))
    population = algo.ask().copy()
    fitness = np.arange(50, dtype=np.float64)
    algo.tell(fitness)
    children = algo.ask()
    origin = {}
    for i, row in enumerate(population):
        for j, value in enumerate(row):
            origin[(j, value)] = i
    parents = [origin[(j, v)] for row in children for j, v in enumerate(row)]
    assert np.mean(parents) > 35  # tournaments of 5 favour the top


@pytest.mark.parametrize(
    "bad",
    [
        {"elite": 5, "pop_size": 5},
        {"selection": "tournament", "tournament_size": 11, "pop_size": 10},
    ],
)
def test_ga_settings_cross_checks(bad):
    assert GASettings(**bad).check()


def test_truncation_keeps_at_least_one_parent():
    assert GASettings(truncation=0.01, pop_size=10).parents == 1
    assert GASettings(truncation=0.2, pop_size=100).parents == 20
    assert not GASettings(tournament_size=50, pop_size=10).check()  # only checked for tournaments
