"""Augmented Random Search, V2-t: Mania, Guy & Recht (2018), Algorithm 2.

H. Mania, A. Guy, B. Recht, "Simple random search provides a competitive approach to
reinforcement learning", arXiv:1803.07055, 2018. Each generation draws N directions
delta_k ~ N(0, I) and asks for the 2N candidates theta +- nu delta_k (`evolve.algorithms.
antithetic`: row 2k is +, row 2k + 1 is -); keeps the b directions with the largest
max(r(+)_k, r(-)_k); and steps

    theta += alpha / (b sigma_R) sum_{top b} (r(+)_k - r(-)_k) delta_k

sigma_R being the standard deviation of the 2b rewards used (numpy's, ddof 0, as the reference
code computes it). theta starts at zero, as in the paper, whose policies are linear; so this
class asks evolve for a linear policy (no hidden layer) by default: an MLP whose weights are all
zero sits at a saddle, where only the output biases have a gradient.

The "V2" of V2-t is the normalisation of the observations by their running mean and std, and the
paper's Hopper-to-Humanoid runs subtract the survival bonus from every reward: evolve does both
for every algorithm (`policy.normalize_obs` and the reward shift), not here. ARS V2 wants
observation normalisation on.

Failed candidates: a pair with a NaN (or infinite) reward has no usable difference and is
dropped; the top b are taken among the valid pairs, and if fewer than b are valid, all of them
are used (b and sigma_R shrink with them). A generation with no valid pair, or whose rewards used
are all equal (sigma_R = 0: every difference is zero too), does not move theta.

Defaults are the paper's V2-t hyperparameters for Hopper-v1 (alpha 0.01, nu 0.025, N 8, b 4);
top_directions 0 means b = N, like the reference code's default `deltas_used = n_directions`.
Where the reference code (modestyachts/ARS, `code/ars.py`) differs from the paper: it selects the
directions whose max reward is at or above the 100 (1 - b / N) percentile, which keeps more than
b on ties and divides by the number kept; it silently lowers b to N when b > N (a config error
here). We keep exactly b, ties broken by index.

Episode starts: each candidate its own (`starts = "own"`, `evolve.core.starts`), as the reference
code plays them: each worker seeds its env once (`env.seed(env_seed)` in `Worker.__init__`) and
every rollout, the + and the - of a direction alike, starts from the next `env.reset()`
(`Worker.rollout`, `code/ars.py`).
"""

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from evolve.algorithms.antithetic import AntitheticSearch
from evolve.config.fields import setting

if TYPE_CHECKING:
    from evolve.policies.vectors import ParameterVectors


@dataclass(frozen=True)
class ARSSettings:
    """The `[ars]` section."""

    step_size: float = setting(0.01, above=0.0, doc="alpha, the step size")
    noise: float = setting(0.025, above=0.0, doc="nu, the std of the exploration noise")
    directions: int = setting(8, low=1, doc="N, directions per generation (2N candidates)")
    top_directions: int = setting(4, low=0, doc="b, the best directions the step uses (0: all N)")

    @property
    def top(self) -> int:
        """b, with 0 standing for N."""
        return self.top_directions or self.directions

    def check(self) -> list[tuple[str, str]]:
        """Cross-field problems as (key, message): b > N."""
        problems: list[tuple[str, str]] = []
        if self.top_directions > self.directions:
            problems.append(("top_directions", f"must be at most directions ({self.directions})"))
        return problems


def ars_step(
    r_plus: np.ndarray, r_minus: np.ndarray, deltas: np.ndarray, top: int, step_size: float
) -> np.ndarray:
    """The V2-t update of theta from one generation, zero when there is nothing to learn.

    Args:
        r_plus: `(N,)` rewards of theta + nu delta_k (NaN: failed).
        r_minus: `(N,)` rewards of theta - nu delta_k.
        deltas: `(N, n)` the standard-normal directions delta_k.
        top: b, how many of the best valid directions to use.
        step_size: alpha.

    Returns:
        `(n,)` float64: alpha / (b sigma_R) sum_{top b} (r(+)_k - r(-)_k) delta_k.

    """
    valid = np.flatnonzero(np.isfinite(r_plus) & np.isfinite(r_minus))
    best = np.maximum(r_plus[valid], r_minus[valid])
    kept = valid[np.argsort(-best, kind="stable")[:top]]
    sigma_r = np.std(np.concatenate([r_plus[kept], r_minus[kept]])) if len(kept) else 0.0
    if sigma_r == 0:
        return np.zeros(deltas.shape[1])
    weights = np.zeros(len(deltas))  # zero outside the top b: no copy of their deltas
    weights[kept] = r_plus[kept] - r_minus[kept]
    return step_size / (len(kept) * sigma_r) * (weights @ deltas)


class ARS(AntitheticSearch[ARSSettings]):
    """ARS V2-t: antithetic directions, the top b by max reward, a std-normalised step."""

    name = "ars"
    Settings = ARSSettings
    config_defaults: ClassVar[dict[str, dict[str, Any]]] = {"policy": {"hidden": []}}
    starts: ClassVar[str] = "own"  # the reference code's (see the module's docstring)

    @classmethod
    def population_size(cls, settings: ARSSettings, n_params: int) -> int:
        """2N: each direction, added and subtracted."""
        return 2 * settings.directions

    def __init__(
        self, settings: ARSSettings, representation: "ParameterVectors", rng: np.random.Generator
    ) -> None:
        super().__init__(settings, representation, rng)
        self.pairs = settings.directions
        self.theta = np.zeros(self.n_params)

    def scale(self) -> float:
        """nu, the same for every parameter."""
        return self.settings.noise

    def learn(self, fitness: np.ndarray, eps: np.ndarray) -> None:
        """One V2-t step from the rewards of the pairs."""
        s = self.settings
        self.theta = self.theta + ars_step(fitness[0::2], fitness[1::2], eps, s.top, s.step_size)
