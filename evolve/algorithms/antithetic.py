"""Antithetic (mirrored) sampling around a centre, shared by OpenAI-ES, PGPE and ARS.

Each generation draws k standard-normal directions eps_i ~ N(0, I) and asks for the 2k candidates
theta + s * eps_i (row 2i) and theta - s * eps_i (row 2i + 1), s being the method's noise scale (a
number, or one std per parameter). Mirroring cancels the even-order terms of the fitness in the
difference F(+) - F(-) of a pair, which is what the three methods step along (Salimans et al.
2017, section 2.3; Sehnke et al. 2010, "symmetric sampling"; Mania et al. 2018, Algorithm 2).

Only eps is kept, k x n float64 (half the population, mirrored on the fly), and only while a
generation is pending: it is drawn from `rng` at the first `ask` after a `tell`, so that a
checkpoint taken between generations holds no noise at all, and one taken between `ask` and
`tell` holds it.
"""

from abc import abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from evolve import invariants
from evolve.core.algorithm import Algorithm, S

if TYPE_CHECKING:
    from evolve.evaluation import Evaluation
    from evolve.policies.vectors import ParameterVectors


def mirrored(theta: np.ndarray, offsets: np.ndarray, dtype: Any = np.float32) -> np.ndarray:
    """Candidates `(2k, n)` of `dtype`: theta + offsets[i] at row 2i, theta - offsets[i] at 2i + 1.

    The sums are done in float64 and cast once, on storing.

    >>> mirrored(np.array([1.0, 2.0]), np.array([[0.5, -0.25]])).tolist()
    [[1.5, 1.75], [0.5, 2.25]]
    """
    k, n = offsets.shape
    out = np.empty((2 * k, n), dtype=dtype)
    np.add(theta, offsets, out=out[0::2], casting="same_kind")
    np.subtract(theta, offsets, out=out[1::2], casting="same_kind")
    return out


class AntitheticSearch(Algorithm[S]):
    """An algorithm whose candidates are mirrored pairs around `theta` (float64, `(n,)`).

    Subclasses set `theta` and `pairs` in `__init__`, and write `scale` (the noise std) and
    `learn` (the update from one generation's fitness, skipped when every candidate failed).
    """

    theta: np.ndarray
    pairs: int
    mirrored_pairs: ClassVar[bool] = True

    @classmethod
    def start_groups(cls, starts: str, asked: int) -> np.ndarray:
        """As `Algorithm.start_groups`; under "pairs" rows 2i and 2i + 1 (pair i) form group i."""
        if starts == "pairs":
            return np.arange(asked, dtype=np.int64) // 2
        return super().start_groups(starts, asked)

    def __init__(
        self, settings: S, representation: "ParameterVectors", rng: np.random.Generator
    ) -> None:
        super().__init__(settings, representation, rng)
        self.n_params, self.dtype = int(representation.n_params), representation.dtype
        self._eps: np.ndarray | None = None
        self._candidates: np.ndarray | None = None

    @abstractmethod
    def scale(self) -> float | np.ndarray:
        """The std of the perturbations: one number, or `(n,)` one per parameter."""

    @abstractmethod
    def learn(self, fitness: np.ndarray, eps: np.ndarray) -> None:
        """Update from the pairs' fitness `(2k,)` (pair i at 2i, 2i + 1) and their `eps` `(k, n)`."""

    def ask(self) -> np.ndarray:
        """The `(2k, n)` mirrored candidates (float32, or 64); the same array until `tell`."""
        if self._candidates is None:
            if self._eps is None:
                self._eps = self.rng.standard_normal((self.pairs, self.n_params))
            self._candidates = mirrored(self.theta, self.scale() * self._eps, self.dtype)
        return self._candidates

    def center(self) -> np.ndarray:
        """The current centre theta, `(1, n)`: the candidate this algorithm stands behind."""
        return self.theta.astype(self.dtype)[None]

    def tell(self, fitness: np.ndarray, evaluation: "Evaluation | None" = None) -> None:
        """Learn from the fitness of `ask`'s candidates (NaN: failed), unless all of them failed.

        Either way the generation is over: the next `ask` draws new directions.
        """
        if self._eps is None:
            raise RuntimeError("tell() without a pending ask()")
        fitness = np.asarray(fitness, dtype=np.float64)
        if fitness.shape != (2 * self.pairs,):
            raise ValueError(f"expected fitness shaped ({2 * self.pairs},), got {fitness.shape}")
        eps, self._eps, self._candidates = self._eps, None, None
        if not np.isnan(fitness).all():
            self.learn(fitness, eps)

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """theta, the pending directions if `ask` was called since the last `tell`, and the RNG."""
        arrays, meta = super().state()
        arrays["theta"] = self.theta.copy()
        if self._eps is not None:
            arrays["eps"] = self._eps.copy()
        return arrays, meta

    def restore(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Return to a saved `state()`: theta and the pending directions must be finite."""
        super().restore(arrays, meta)
        self.theta = invariants.real_array("theta", arrays["theta"], (self.n_params,))
        eps = arrays.get("eps")
        shape = (self.pairs, self.n_params)
        self._eps = None if eps is None else invariants.real_array("eps", eps, shape)
        self._candidates = None
