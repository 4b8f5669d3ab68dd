"""CMA-ES: hand-computed updates, exact state round trips, failures, and pycma as the reference."""

import io
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from evolve.algorithms.cma_es import CMAES, FULL_MAX_PARAMS, CMAESSettings, Parameters

cma = pytest.importorskip("cma")  # pycma: a test-only dependency, the reference implementation


def make(n, seed=0, **settings):
    representation = SimpleNamespace(n_params=n, dtype=np.dtype(np.float32))
    return CMAES(CMAESSettings(**settings), representation, np.random.default_rng(seed))


def sphere(x):
    return np.sum((x - 1) ** 2, axis=1)


def rosenbrock(x):
    return np.sum(100 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1 - x[:, :-1]) ** 2, axis=1)


def rastrigin(x):
    z = x - 2  # the start, 0, is a local optimum two basins away from the global one
    return 10 * z.shape[1] + np.sum(z**2 - 10 * np.cos(2 * np.pi * z), axis=1)


def saved(algo):
    """`algo.state()` as it comes back from a checkpoint: npz without pickles, JSON metadata."""
    arrays, meta = algo.state()
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    buffer.seek(0)
    with np.load(buffer, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    return arrays, json.loads(json.dumps(meta))


# --- strategy parameters -------------------------------------------------------------------------


@pytest.mark.parametrize("n", [2, 3, 5, 10, 33, 100, 1000])
def test_default_population_is_pycmas(n):
    lam = 4 + math.floor(3 * math.log(n))
    es = cma.CMAEvolutionStrategy(np.zeros(n), 1.0, {"verbose": -9})
    assert Parameters.default(n).lam == lam == es.popsize
    assert make(n).ask().shape == (lam, n)
    assert make(1).ask().shape == (4, 1)


@pytest.mark.parametrize("n, pop_size", [(10, 0), (10, 50), (300, 0)])
def test_weights_and_mueff(n, pop_size):
    p = Parameters.default(n, pop_size)
    assert p.mu == p.lam // 2 and len(p.weights) == p.mu
    assert math.isclose(p.weights.sum(), 1.0)
    assert np.all(p.weights > 0) and np.all(np.diff(p.weights) < 0)
    raw = np.log((p.lam + 1) / 2) - np.log(np.arange(1, p.mu + 1))
    assert math.isclose(p.mueff, raw.sum() ** 2 / np.sum(raw**2))
    pycma = cma.CMAEvolutionStrategy(np.zeros(n), 1.0, {"verbose": -9, "popsize": p.lam}).sp
    assert np.allclose(p.weights, pycma.weights[: p.mu])
    assert math.isclose(p.mueff, pycma.weights.mueff)


def test_diagonal_learning_rates_are_scaled_by_n_plus_2_over_3():
    full, sep = Parameters.default(50), Parameters.default(50, diagonal=True)
    assert math.isclose(sep.c1, full.c1 * 52 / 3) and math.isclose(sep.cmu, full.cmu * 52 / 3)
    tiny = Parameters.default(2, 100, diagonal=True)  # large mu_eff: cmu capped at 1 - c1
    assert math.isclose(tiny.c1 + tiny.cmu, 1.0)


def test_auto_covariance_threshold():
    assert make(FULL_MAX_PARAMS).full and not make(FULL_MAX_PARAMS + 1).full
    assert make(FULL_MAX_PARAMS + 1, covariance="full").full
    assert not make(3, covariance="diagonal").full


@pytest.mark.parametrize(
    "settings, keys",
    [
        ({}, []),
        ({"pop_size": 4}, []),
        ({"pop_size": 1}, ["pop_size"]),
        ({"pop_size": 3}, ["pop_size"]),
    ],
)
def test_check(settings, keys):
    assert [key for key, _ in CMAESSettings(**settings).check()] == keys


# --- one update by hand --------------------------------------------------------------------------


@pytest.mark.parametrize("covariance", ["full", "diagonal"])
def test_first_tell_by_hand(covariance):
    n, sigma = 6, 0.3
    algo = make(n, seed=3, sigma=sigma, covariance=covariance)
    p = algo.params
    x = algo.ask()
    y = algo.steps.copy()  # C = I: the steps are standard normal
    assert not algo.center().any() and np.array_equal(x, (sigma * y).astype(np.float32))
    fitness = -sphere(x.astype(np.float64))
    algo.tell(fitness, None)

    best = np.argsort(-fitness)[: p.mu]
    step = p.weights @ y[best]
    assert np.allclose(algo.center()[0], p.weights @ x[best].astype(np.float64), atol=1e-6)
    assert np.allclose(algo.mean, sigma * step)
    ps = math.sqrt(p.cs * (2 - p.cs) * p.mueff) * step
    ps_unbiased = np.linalg.norm(ps) / math.sqrt(1 - (1 - p.cs) ** 2)
    assert ps_unbiased < (1.4 + 2 / (n + 1)) * p.chi_n  # h_sigma = 1: p_c is not stalled
    pc = math.sqrt(p.cc * (2 - p.cc) * p.mueff) * step
    assert np.allclose(algo.ps, ps) and np.allclose(algo.pc, pc)
    C = (1 - p.c1 - p.cmu) * np.eye(n) + p.c1 * np.outer(pc, pc)
    C += p.cmu * sum(w * np.outer(yi, yi) for w, yi in zip(p.weights, y[best], strict=True))
    assert np.allclose(algo.cov.C, C if covariance == "full" else np.diag(C))
    norm_ps = np.linalg.norm(ps)
    assert math.isclose(algo.sigma, sigma * math.exp(p.cs / p.damps * (norm_ps / p.chi_n - 1)))


def test_h_sigma_stalls_the_rank_one_path_while_sigma_grows_fast():
    n = 10
    algo = make(n, sigma=1e-3, covariance="diagonal")
    p, stalled = algo.params, 0
    for _ in range(10):  # a linear function from a tiny step size: p_sigma grows long
        pc, C, y, x = algo.pc.copy(), algo.cov.C.copy(), algo.steps.copy(), algo.ask()
        fitness = x.sum(axis=1, dtype=np.float64)
        algo.tell(fitness, None)
        ps_unbiased = np.linalg.norm(algo.ps) / math.sqrt(1 - (1 - p.cs) ** (2 * algo.updates))
        if ps_unbiased >= (1.4 + 2 / (n + 1)) * p.chi_n:
            stalled += 1
            assert np.allclose(algo.pc, (1 - p.cc) * pc)
            keep = 1 - p.c1 - p.cmu + p.c1 * p.cc * (2 - p.cc)
            rank_mu = p.weights @ y[np.argsort(-fitness)[: p.mu]] ** 2
            assert np.allclose(algo.cov.C, keep * C + p.c1 * algo.pc**2 + p.cmu * rank_mu)
    assert stalled >= 3 and algo.sigma > 2e-3


def test_full_covariance_stays_symmetric_and_decomposed():
    algo = make(100, covariance="full")
    for _ in range(5 * algo.cov.every):
        algo.tell(-rosenbrock(algo.ask().astype(np.float64)), None)
    cov = algo.cov  # just decomposed
    assert cov.every > 1 and cov.age == 0 and np.array_equal(cov.C, cov.C.T)
    assert np.all(cov.D > 0) and np.allclose(cov.B * cov.D**2 @ cov.B.T, cov.C)


# --- determinism, state, failures ----------------------------------------------------------------


def run(algo, generations, fail_every=0):
    """Ask and tell on the sphere, failing (NaN) every `fail_every`-th candidate; the asks."""
    asked = []
    for _ in range(generations):
        x = algo.ask()
        asked.append(x.copy())
        fitness = -sphere(x.astype(np.float64))
        if fail_every:
            fitness[::fail_every] = np.nan
        algo.tell(fitness, None)
    asked.append(algo.ask().copy())
    return asked


@pytest.mark.parametrize("covariance", ["full", "diagonal"])
def test_same_seed_same_candidates(covariance):
    a, b, c = (make(20, seed=s, covariance=covariance) for s in (7, 7, 8))
    for x, y, z in zip(run(a, 8), run(b, 8), run(c, 8), strict=True):
        assert x.dtype == np.float32 and np.array_equal(x, y) and not np.array_equal(x, z)


@pytest.mark.parametrize("covariance", ["full", "diagonal"])
def test_state_round_trip_is_exact(covariance):
    n = 200  # full: C is decomposed every 3 updates; the save falls between two
    original = make(n, seed=1, covariance=covariance, init_std=0.5)
    run(original, 4, fail_every=5)
    if covariance == "full":
        assert original.cov.every == 3 and original.cov.age == 1
    arrays, meta = saved(original)
    assert all(a.dtype != object for a in arrays.values())
    copy = make(n, seed=99, covariance=covariance)
    copy.restore(arrays, meta)
    assert np.array_equal(copy.ask(), original.ask())
    for x, y in zip(run(original, 7, fail_every=5), run(copy, 7, fail_every=5), strict=True):
        assert np.array_equal(x, y)
    assert np.array_equal(copy.center(), original.center())
    for (key, a), b in zip(original.state()[0].items(), copy.state()[0].values(), strict=True):
        assert np.array_equal(a, b), key


def test_ask_is_the_same_array_until_tell():
    algo = make(5)
    x = algo.ask()
    assert algo.ask() is x and x.dtype == np.float32 and x.shape == (algo.params.lam, 5)
    assert algo.center().dtype == np.float32 and algo.center().shape == (1, 5)
    algo.tell(-sphere(x.astype(np.float64)), None)
    assert not np.array_equal(algo.ask(), x)


def test_failed_candidates_rank_last():
    algo = make(8, seed=2, sigma=0.5)
    p, x = algo.params, algo.ask().astype(np.float64)
    fitness = -sphere(x)
    fitness[np.argsort(-fitness)[:2]] = np.nan  # the two best fail
    algo.tell(fitness, None)
    valid = np.flatnonzero(~np.isnan(fitness))
    best = valid[np.argsort(-fitness[valid])][: p.mu]
    assert np.allclose(algo.center()[0], p.weights @ x[best], atol=1e-6)
    assert np.all(np.isfinite(algo.ask()))


def test_learns_despite_failures():
    algo = make(5, seed=4, sigma=0.5)
    run(algo, 200, fail_every=3)
    assert sphere(algo.center().astype(np.float64))[0] < 1e-6


@pytest.mark.parametrize("covariance", ["full", "diagonal"])
@pytest.mark.parametrize("value", [np.nan, 1.0])
def test_generations_without_a_ranking_change_nothing(covariance, value):
    algo = make(10, covariance=covariance)
    run(algo, 3)
    before, x = saved(algo), algo.ask()
    algo.tell(np.full(len(x), value), None)  # all failed, or all equal
    arrays, meta = saved(algo)
    assert not np.array_equal(algo.ask(), x) and np.all(np.isfinite(algo.ask()))
    assert meta["sigma"] == before[1]["sigma"] and meta["updates"] == before[1]["updates"]
    for key in ("mean", "C", "ps", "pc"):
        assert np.array_equal(arrays[key], before[0][key])
    run(algo, 3)
    assert np.all(np.isfinite(algo.ask()))


# --- against pycma -------------------------------------------------------------------------------


def evolve_evals(f, n, lam, sigma, covariance, target, seed, budget):
    """Evaluations until a candidate of evolve's CMA-ES reaches `target` (inf if not in budget)."""
    algo = make(n, seed=seed, pop_size=lam, sigma=sigma, covariance=covariance)
    evals = 0
    while evals < budget:
        values = f(algo.ask().astype(np.float64))
        evals += len(values)
        if values.min() <= target:
            return evals
        algo.tell(-values, None)
    return math.inf


def pycma_evals(f, n, lam, sigma, covariance, target, seed, budget):
    """The same for pycma from the same start, step size and population; its stops disabled."""
    options = {
        "seed": seed + 1,  # pycma draws a random seed for 0
        "popsize": lam,
        "CMA_diagonal": covariance == "diagonal",
        "verbose": -9,
        **dict.fromkeys(("tolx", "tolfun", "tolfunhist", "tolflatfitness"), 0),
        "tolstagnation": np.inf,
    }
    es = cma.CMAEvolutionStrategy(np.zeros(n), sigma, options)
    evals = 0
    while evals < budget:
        x = es.ask()
        values = f(np.asarray(x))
        evals += len(values)
        if values.min() <= target:
            return evals
        es.tell(x, values.tolist())
    return math.inf


# (function, n, lambda (0: default), sigma0, covariance, target, seeds, budget)
REFERENCE_CASES = [
    (sphere, 10, 0, 0.5, "full", 1e-8, 5, 5_000),
    (sphere, 10, 0, 0.5, "diagonal", 1e-8, 5, 5_000),
    (rosenbrock, 8, 0, 0.5, "full", 1e-8, 5, 20_000),
    # sep-CMA-ES needs ~20x the evaluations along Rosenbrock's curved valley: a smaller case
    (rosenbrock, 5, 0, 0.5, "diagonal", 1e-3, 3, 80_000),
    (rastrigin, 3, 200, 2.0, "full", 1e-5, 5, 40_000),
    (rastrigin, 3, 200, 2.0, "diagonal", 1e-5, 5, 40_000),
]


@pytest.mark.parametrize(
    "case", REFERENCE_CASES, ids=[f"{c[0].__name__}-{c[1]}-{c[4]}" for c in REFERENCE_CASES]
)
def test_as_fast_as_pycma(case):
    f, n, lam, sigma, covariance, target, seeds, budget = case
    lam = lam or Parameters.default(n).lam
    args = (f, n, lam, sigma, covariance, target)
    ours = np.median([evolve_evals(*args, seed, budget) for seed in range(seeds)])
    reference = np.median([pycma_evals(*args, seed, budget) for seed in range(seeds)])
    assert math.isfinite(ours) and math.isfinite(reference)
    assert 0.4 <= ours / reference <= 2.5, (ours, reference)
