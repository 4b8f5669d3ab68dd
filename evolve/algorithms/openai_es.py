"""OpenAI-ES, the evolution strategy of Salimans et al. (2017), with mirrored pairs and Adam.

T. Salimans, J. Ho, X. Chen, S. Sidor, I. Sutskever, "Evolution Strategies as a Scalable
Alternative to Reinforcement Learning", arXiv:1703.03864, 2017: Algorithm 1 and its refinements.
Each generation asks for pop_size / 2 mirrored ("antithetic") pairs theta +- sigma * eps_i
(`evolve.algorithms.antithetic`), shapes the fitness into centered ranks in [-0.5, 0.5] over the
whole population (the paper's rank-based fitness shaping, as its code computes it:
`shaping.centered_ranks`, failed candidates lowest), estimates the search gradient

    g = 1 / (n sigma) sum_i F_i eps_i = 1 / (n sigma) sum_pairs (F(+) - F(-)) eps_i   (n = pop_size)

subtracts L2 weight decay as the reference code does (g - l2_coeff * theta) and takes one Adam
ascent step (`optimizers.Adam`).

Defaults: noise_std 0.02, learning_rate 0.01 (Adam) and l2_coeff 0.005 are those of the paper's
MuJoCo experiments, as in the reference code's `configurations/humanoid.json`
(openai/evolution-strategies-starter); Adam's eps is that code's 1e-8. pop_size 50 is evolve's
(the paper's batches are far larger, 10,000 episodes for Humanoid): at one episode per candidate
it took fewer env steps than 100 on every classic preset measured (docs/results.md). theta starts as
the reference code's network does (`init = "normc"`, `policies.initialisers.normalised_columns`):
zero biases and small outputs that still depend on the observation. Evolve's earlier N(0, 0.1)
start (`init = "normal"`) could hold one action in every state, where perturbations of sigma 0.02
change nothing and the search never moves: seed 1 of `cartpole` scored 9.3 at every generation.

Where the reference code differs from the paper:
- It computes g = 1 / n sum (F(+) - F(-)) eps_i, without the 1 / sigma (es.py, `g /=
  returns_n2.size`). Adam is blind to the scale of g, except against its eps and the weight decay:
  there the decay is 1 / sigma = 50 times stronger, relative to g, than here. We follow the paper.
- It draws eps from a fixed shared table of float32 noise; here eps is fresh float64 noise.
- Ties between equal ranks: its `argsort` breaks them in an unspecified order, `centered_ranks`
  by index (so within a tied pair F(+) ranks above F(-)).

Episode starts: each candidate its own (`starts = "own"`, `evolve.core.starts`), as the reference
code plays them: a worker's + and - rollouts of one noise index each call `policy.rollout(env)`
(`run_worker`, `es_distributed/es.py`), which starts from an unseeded `env.reset()`
(`Policy.rollout`, `es_distributed/policies.py`): the two of a pair do not share a start.
"""

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from evolve.algorithms.antithetic import AntitheticSearch
from evolve.algorithms.optimizers import Adam, prefixed, unprefixed
from evolve.config.fields import setting
from evolve.core.shaping import centered_ranks
from evolve.policies.initialisers import normalised_columns

if TYPE_CHECKING:
    from evolve.policies.vectors import ParameterVectors


@dataclass(frozen=True)
class OpenAIESSettings:
    """The `[openai-es]` section."""

    pop_size: int = setting(50, low=2, doc="candidates per generation: pop_size / 2 mirrored pairs")
    noise_std: float = setting(0.02, above=0.0, doc="sigma, the std of the perturbations")
    learning_rate: float = setting(0.01, above=0.0, doc="Adam's step size")
    l2_coeff: float = setting(0.005, low=0.0, doc="L2 weight decay: the step follows g - l2 theta")
    init: str = setting(
        "normc",
        choices=("normc", "normal"),
        before="normal",
        doc=(
            "initial theta: normc, the reference code's network initialisation (each unit's "
            "weights of norm 1, 0.01 on the output layer, zero biases); normal: N(0, init_std). "
            "A run made before this key existed resumes with normal"
        ),
    )
    init_std: float = setting(
        0.1, low=0.0, doc="std of the initial theta with init = normal, N(0, init_std) (0: zeros)"
    )

    def check(self) -> list[tuple[str, str]]:
        """Cross-field problems as (key, message): an odd pop_size (pairs)."""
        problems: list[tuple[str, str]] = []
        if self.pop_size % 2:
            problems.append(("pop_size", "must be even: candidates come in mirrored pairs"))
        return problems


def search_gradient(
    f_plus: np.ndarray, f_minus: np.ndarray, eps: np.ndarray, sigma: float
) -> np.ndarray:
    """The paper's estimate of grad E[F(theta + sigma eps)] from mirrored pairs.

    g = 1 / (n sigma) sum_i (F(+)_i - F(-)_i) eps_i, n = 2k the number of candidates; for a linear
    F(x) = a . x and raw fitness, its expectation is exactly a.

    Args:
        f_plus: `(k,)` (shaped) fitness of theta + sigma eps_i.
        f_minus: `(k,)` (shaped) fitness of theta - sigma eps_i.
        eps: `(k, n_params)` standard-normal directions.
        sigma: the perturbation std.

    Returns:
        `(n_params,)` float64.

    """
    return (f_plus - f_minus) @ eps / (2 * len(eps) * sigma)


class OpenAIES(AntitheticSearch[OpenAIESSettings]):
    """OpenAI-ES: mirrored Gaussian perturbations, centered ranks, weight decay, Adam."""

    name = "openai-es"
    Settings = OpenAIESSettings
    starts: ClassVar[str] = "own"  # the reference code's (see the module's docstring)

    def __init__(
        self,
        settings: OpenAIESSettings,
        representation: "ParameterVectors",
        rng: np.random.Generator,
    ) -> None:
        super().__init__(settings, representation, rng)
        self.pairs = settings.pop_size // 2
        if settings.init == "normc":
            self.theta = normalised_columns(representation.layout, 0.01, rng)
        else:
            self.theta = settings.init_std * rng.standard_normal(self.n_params)
        self.adam = Adam(self.n_params, lr=settings.learning_rate, eps=1e-8)

    def scale(self) -> float:
        """sigma, the same for every parameter."""
        return self.settings.noise_std

    def learn(self, fitness: np.ndarray, eps: np.ndarray) -> None:
        """One Adam step up the rank-shaped search gradient, less the weight decay."""
        s = self.settings
        ranks = centered_ranks(fitness)
        g = search_gradient(ranks[0::2], ranks[1::2], eps, s.noise_std)
        self.theta = self.adam.step(self.theta, g - s.l2_coeff * self.theta)

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """theta, Adam's moments, the pending directions and the RNG state."""
        arrays, meta = super().state()
        adam_arrays, meta["adam"] = self.adam.state()
        return {**arrays, **prefixed("adam", adam_arrays)}, meta

    def restore(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Return to a saved `state()`."""
        super().restore(arrays, meta)
        self.adam.restore(unprefixed("adam", arrays), meta["adam"])
