"""evolve's CMA-ES against pycma: test functions, and the evaluations each takes to a target.

Both start from the same mean (zeros), step size and population; pycma's own stops are
disabled, so that each runs until a candidate reaches the target or the budget is spent. Every
function is minimised and vectorised over rows of candidates. The ill-conditioned ones (ellipsoid,
cigar, discus, condition 1e6) are rotated by a fixed random orthogonal matrix, so that no
coordinate system favours a diagonal covariance, and have their optimum at `OPTIMUM` (ones).
evolve's candidates are evaluated in float64 (`mean + sigma * steps`, what its `tell` learns
from), not as the float32 that policies get, so that the comparison is of the algorithms alone.

Both run on one BLAS thread: at these sizes a second one only waits for the first, and on a
loaded machine far longer (200 generations at n = 40 took 9 s with OpenBLAS's 2 threads, 0.6 s
with 1, on this project's 2 cores at load 10).

`tests/test_cma_es.py` runs small cases of these; `benchmarks/cma_vs_pycma.py` the table.
"""

import math
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from evolve.algorithms.cma_es import CMAES, CMAESSettings

Function = Callable[[np.ndarray], np.ndarray]

CONDITION = 1e6
OPTIMUM = 1.0  # every coordinate of the optimum of the shifted functions


def rotation(n: int) -> np.ndarray:
    """A fixed random orthogonal n x n matrix (QR of a seeded Gaussian, signs made unique)."""
    q, r = np.linalg.qr(np.random.default_rng(n).standard_normal((n, n)))
    return q * np.sign(np.diag(r))


def _rotated(x: np.ndarray) -> np.ndarray:
    return (x - OPTIMUM) @ rotation(x.shape[1]).T


def sphere(x: np.ndarray) -> np.ndarray:
    """sum (x_i - 1)^2."""
    return np.sum((x - OPTIMUM) ** 2, axis=1)


def ellipsoid(x: np.ndarray) -> np.ndarray:
    """sum 1e6^(i / (n - 1)) z_i^2, z the rotated x - 1."""
    n = x.shape[1]
    return _rotated(x) ** 2 @ CONDITION ** (np.arange(n) / (n - 1))


def axis_ellipsoid(x: np.ndarray) -> np.ndarray:
    """The ellipsoid unrotated, its axes the coordinates': where a diagonal C suffices."""
    n = x.shape[1]
    return (x - OPTIMUM) ** 2 @ CONDITION ** (np.arange(n) / (n - 1))


def cigar(x: np.ndarray) -> np.ndarray:
    """z_1^2 + 1e6 sum_{i>1} z_i^2: one long axis."""
    z2 = _rotated(x) ** 2
    return z2[:, 0] + CONDITION * z2[:, 1:].sum(axis=1)


def discus(x: np.ndarray) -> np.ndarray:
    """1e6 z_1^2 + sum_{i>1} z_i^2: one short axis."""
    z2 = _rotated(x) ** 2
    return CONDITION * z2[:, 0] + z2[:, 1:].sum(axis=1)


def rosenbrock(x: np.ndarray) -> np.ndarray:
    """sum 100 (x_{i+1} - x_i^2)^2 + (1 - x_i)^2."""
    return np.sum(100 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1 - x[:, :-1]) ** 2, axis=1)


def rastrigin(x: np.ndarray) -> np.ndarray:
    """10 n + sum z_i^2 - 10 cos(2 pi z_i), z = x - 2: the start, 0, two basins away."""
    z = x - 2
    return 10 * z.shape[1] + np.sum(z**2 - 10 * np.cos(2 * np.pi * z), axis=1)


def ackley(x: np.ndarray) -> np.ndarray:
    """Ackley's function of z = x - 1.5 (minimum 0), many shallow local minima on a funnel."""
    z = x - 1.5
    return (
        20
        + math.e
        - 20 * np.exp(-0.2 * np.sqrt(np.mean(z**2, axis=1)))
        - np.exp(np.mean(np.cos(2 * np.pi * z), axis=1))
    )


SCHWEFEL_MIN = 420.968746  # the optimum's coordinate, inside the box [-500, 500]


def schwefel(x: np.ndarray) -> np.ndarray:
    """418.9829 n - sum x_i sin(sqrt|x_i|) in the box [-500, 500]^n, quadratic outside it.

    Its best local minima lie far apart near the box's corners; the global one is at 420.97 in
    every coordinate (value about 1.3e-5 n).
    """
    inside = np.clip(x, -500, 500)
    penalty = np.sum((x - inside) ** 2, axis=1)
    return (
        418.9829 * x.shape[1] - np.sum(inside * np.sin(np.sqrt(np.abs(inside))), axis=1) + penalty
    )


FUNCTIONS = {
    f.__name__: f
    for f in (
        sphere,
        ellipsoid,
        axis_ellipsoid,
        cigar,
        discus,
        rosenbrock,
        rastrigin,
        ackley,
        schwefel,
    )
}


@dataclass(frozen=True)
class Case:
    """A function in n dimensions, from zeros with step size sigma, to a target, within a budget."""

    function: str
    n: int
    sigma: float
    target: float
    budget: int
    pop_size: int = 0  # 0: the default 4 + floor(3 ln n)
    covariance: str = "full"

    def lam(self) -> int:
        """The population size both use."""
        return self.pop_size or 4 + int(3 * math.log(self.n))

    def label(self) -> str:
        """function-n, with the population and covariance where not the defaults."""
        pop = f"-lam{self.pop_size}" if self.pop_size else ""
        sep = "-sep" if self.covariance == "diagonal" else ""
        return f"{self.function}-{self.n}{pop}{sep}"


@threadpool_limits.wrap(limits=1, user_api="blas")
def evolve_evals(case: Case, seed: int, **settings: Any) -> float:
    """Evaluations until a candidate of evolve's CMA-ES reaches the target (inf: not in budget)."""
    f = FUNCTIONS[case.function]
    algo = CMAES(
        CMAESSettings(
            pop_size=case.lam(), sigma=case.sigma, covariance=case.covariance, **settings
        ),
        SimpleNamespace(n_params=case.n, dtype=np.dtype(np.float32)),  # type: ignore[arg-type]
        np.random.default_rng(seed),
    )
    evals = 0
    while evals < case.budget:
        values = f(algo.mean + algo.sigma * algo.steps)
        evals += len(values)
        if values.min() <= case.target:
            return evals
        algo.tell(-values, None)
    return math.inf


@threadpool_limits.wrap(limits=1, user_api="blas")
def pycma_evals(case: Case, seed: int, **options: Any) -> float:
    """The same for pycma (its defaults, active CMA included), its stops disabled."""
    import cma  # a test-only dependency

    f = FUNCTIONS[case.function]
    options = {
        "seed": seed + 1,  # pycma draws a random seed for 0
        "popsize": case.lam(),
        "CMA_diagonal": case.covariance == "diagonal",
        "verbose": -9,
        **dict.fromkeys(("tolx", "tolfun", "tolfunhist", "tolflatfitness"), 0),
        "tolstagnation": np.inf,
        "tolconditioncov": np.inf,
        **options,
    }
    es = cma.CMAEvolutionStrategy(np.zeros(case.n), case.sigma, options)
    evals = 0
    while evals < case.budget:
        x = es.ask()
        values = f(np.asarray(x))
        evals += len(values)
        if values.min() <= case.target:
            return evals
        es.tell(x, values.tolist())
    return math.inf
