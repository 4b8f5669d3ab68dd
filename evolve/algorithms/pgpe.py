"""PGPE with symmetric sampling, a per-parameter std and the ClipUp optimiser, as EvoTorch runs it.

F. Sehnke, C. Osendorfer, T. Rueckstiess, A. Graves, J. Peters, J. Schmidhuber, "Parameter-exploring
policy gradients", Neural Networks 23(4), 2010: a Gaussian N(mu, diag(sigma^2)) over the
parameters, sampled in symmetric pairs mu +- sigma * eps_i (`evolve.algorithms.antithetic`).
N. E. Toklu, P. Liskowski, R. K. Srivastava, "ClipUp: A Simple and Powerful Optimizer for
Distribution-based Policy Evolution", PPSN 2020: the centre steps with ClipUp
(`optimizers.ClipUp`). EvoTorch's `PGPE` (nnaisense/evotorch, `algorithms/distributed/
gaussian.py`, `distributions.py`) puts them together; this follows it. With the fitness shaped
into centered ranks w (`shaping.centered_ranks`; failed candidates lowest) and the k pairs'
offsets z_i = sigma * eps_i:

    grad_mu    = 1 / k sum_i (w(+)_i - w(-)_i) / 2 * z_i                  (ClipUp, ascent)
    grad_sigma = 1 / k sum_i (w(+)_i + w(-)_i) / 2 * (z_i^2 - sigma^2) / sigma
    sigma      = clip(sigma + stdev_learning_rate * grad_sigma, (1 +- stdev_max_change) sigma)

Centered ranks average zero, so (w(+) + w(-)) / 2 needs no baseline: a pair better than the
average widens sigma where its offsets were wide and narrows it where they were narrow. Sehnke et
al. use the rewards, less a moving-average baseline and scaled by the best reward seen; EvoTorch,
like estool's PEPG before it, ranks instead and clips each std's relative change: we follow it.

The initial std is EvoTorch's `radius_init`, the norm of the std vector: each of the n parameters
starts with sigma = radius_init / sqrt(n), so the radius, like ClipUp's step, is a length in
parameter space, whatever n. The centre starts at zero (EvoTorch's NEProblem draws it in +-1e-5).

Defaults are those of the ClipUp paper's LunarLanderContinuous experiment, as EvoTorch's
`examples/scripts/rl_clipup.py` reproduces it, but for the population: pop_size 50, where the
paper has 200, because on the classic presets at one episode per candidate 50 took fewer env
steps everywhere it was measured (docs/results.md: CartPole 142,124 against 406,430, Acrobot
5/5 against 4/5, LunarLander 667,651 against 1,810,434, medians over seeds); max_speed 0.3 with
center_learning_rate = max_speed / 2 = 0.15 (the paper's rule; that script now uses 0.75 x
max_speed), radius_init 4.5 = 15 x max_speed (that script's rule for every experiment),
stdev_learning_rate 0.1, and momentum 0.9 and stdev_max_change 0.2, EvoTorch's own defaults.

Episode starts: each candidate its own (`starts = "own"`, `evolve.core.starts`), as EvoTorch
plays them: `GymNE._rollout` (`neuroevolution/gymne.py`) starts every episode with a `reset_env`
of the problem's one env, never reseeded, so the two of a pair start apart. estool's PEPG shares
one seed within a pair (`train.py`: `seeds = seeds + seeds` when antithetic, its `es.py` putting
+eps and -eps half a population apart): `evaluation.starts = "pairs"` plays it that way.
"""

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from evolve import invariants
from evolve.algorithms.antithetic import AntitheticSearch
from evolve.algorithms.optimizers import ClipUp, prefixed, unprefixed
from evolve.config.fields import setting
from evolve.core.shaping import centered_ranks

if TYPE_CHECKING:
    from evolve.policies.vectors import ParameterVectors


@dataclass(frozen=True)
class PGPESettings:
    """The `[pgpe]` section."""

    pop_size: int = setting(
        50, low=2, doc="candidates per generation: pop_size / 2 symmetric pairs"
    )
    center_learning_rate: float = setting(0.15, above=0.0, doc="ClipUp's step size (a length)")
    max_speed: float = setting(
        0.0, low=0.0, doc="ClipUp's largest step length (0: 2 x center_learning_rate)"
    )
    momentum: float = setting(0.9, low=0.0, high=1.0, doc="ClipUp's momentum")
    stdev_learning_rate: float = setting(0.1, low=0.0, doc="learning rate of the stds (0: fixed)")
    stdev_max_change: float = setting(
        0.2, above=0.0, doc="largest relative change of each std in one generation"
    )
    radius_init: float = setting(
        4.5, above=0.0, doc="norm of the initial std vector: each std is radius_init / sqrt(n)"
    )

    def check(self) -> list[tuple[str, str]]:
        """Cross-field problems as (key, message): an odd pop_size, sigma reaching 0."""
        problems: list[tuple[str, str]] = []
        if self.pop_size % 2:
            problems.append(("pop_size", "must be even: candidates come in symmetric pairs"))
        if self.stdev_max_change >= 1:
            problems.append(("stdev_max_change", "must be < 1, or a std could shrink to 0"))
        return problems


def pgpe_gradients(
    w_plus: np.ndarray, w_minus: np.ndarray, eps: np.ndarray, stdev: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """PGPE's symmetric-sampling gradients of the centre and the stds, as EvoTorch computes them.

    Args:
        w_plus: `(k,)` shaped fitness of mu + stdev * eps_i.
        w_minus: `(k,)` shaped fitness of mu - stdev * eps_i.
        eps: `(k, n)` standard-normal directions.
        stdev: `(n,)` the stds they were scaled by.

    Returns:
        grad_mu and grad_sigma, each `(n,)` float64.

    """
    k = len(eps)
    grad_mu = stdev * (((w_plus - w_minus) / 2) @ eps) / k
    # (z^2 - sigma^2) / sigma = sigma (eps^2 - 1); einsum avoids a (k, n) temporary.
    average = (w_plus + w_minus) / 2
    grad_sigma = stdev * (np.einsum("k,kn,kn->n", average, eps, eps) - average.sum()) / k
    return grad_mu, grad_sigma


def clipped_stdev(
    stdev: np.ndarray, gradient: np.ndarray, learning_rate: float, max_change: float
) -> np.ndarray:
    """The new stds: stdev + learning_rate * gradient, each within 1 +- max_change of its old value.

    >>> clipped_stdev(np.ones(3), np.array([5.0, -5.0, 0.5]), 0.1, 0.2).tolist()
    [1.2, 0.8, 1.05]
    """
    return np.clip(
        stdev + learning_rate * gradient, (1 - max_change) * stdev, (1 + max_change) * stdev
    )


class PGPE(AntitheticSearch[PGPESettings]):
    """PGPE: symmetric pairs, centered ranks, adaptive per-parameter std, ClipUp on the centre."""

    name = "pgpe"
    Settings = PGPESettings
    starts: ClassVar[str] = "own"  # EvoTorch's (see the module's docstring)

    def __init__(
        self, settings: PGPESettings, representation: "ParameterVectors", rng: np.random.Generator
    ) -> None:
        super().__init__(settings, representation, rng)
        self.pairs = settings.pop_size // 2
        self.theta = np.zeros(self.n_params)
        self.stdev = np.full(self.n_params, settings.radius_init / np.sqrt(self.n_params))
        self.clipup = ClipUp(
            self.n_params,
            settings.center_learning_rate,
            settings.max_speed or None,
            settings.momentum,
        )

    def scale(self) -> np.ndarray:
        """The per-parameter stds."""
        return self.stdev

    def learn(self, fitness: np.ndarray, eps: np.ndarray) -> None:
        """A ClipUp step of the centre and a clipped step of the stds, from the same ranks."""
        s = self.settings
        ranks = centered_ranks(fitness)
        grad_mu, grad_sigma = pgpe_gradients(ranks[0::2], ranks[1::2], eps, self.stdev)
        self.theta = self.clipup.step(self.theta, grad_mu)
        self.stdev = clipped_stdev(
            self.stdev, grad_sigma, s.stdev_learning_rate, s.stdev_max_change
        )

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The centre, the stds, ClipUp's velocity, the pending directions and the RNG state."""
        arrays, meta = super().state()
        clipup_arrays, meta["clipup"] = self.clipup.state()
        return {**arrays, "stdev": self.stdev.copy(), **prefixed("clipup", clipup_arrays)}, meta

    def restore(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Return to a saved `state()`: the stds must be finite and > 0."""
        super().restore(arrays, meta)
        self.stdev = invariants.real_array("stdev", arrays["stdev"], (self.n_params,), above=0.0)
        self.clipup.restore(unprefixed("clipup", arrays), meta["clipup"])
