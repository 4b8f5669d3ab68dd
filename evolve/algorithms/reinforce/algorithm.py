"""REINFORCE (Williams 1992), as in the classic CartPole introduction: the gradient baseline.

One generation is one iteration: play `evaluation.episodes` episodes with the stochastic policy,
compute each action's discounted return, normalise the returns of all the iteration's episodes
together into advantages, and step Adam up the mean of advantage * grad log pi(a|s). The
mathematics, line by line against the textbook, is in `evolve.algorithms.reinforce.gradient`.
The history's statistics are over the iteration's episode returns, and the champion is the
current policy (its sampled returns are not comparable from one iteration to the next).
"""

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from evolve import invariants
from evolve.algorithms import gradients
from evolve.algorithms.optimizers import Adam, prefixed, unprefixed
from evolve.algorithms.reinforce import gradient as pg
from evolve.config.fields import setting
from evolve.core.algorithm import POLICY_GRADIENT, Algorithm
from evolve.policies.heads import BoxHead
from evolve.policies.initialisers import glorot_uniform
from evolve.policies.vectors import ParameterVectors

if TYPE_CHECKING:
    from evolve.evaluation import Evaluation

log = logging.getLogger("evolve.reinforce")


@dataclass(frozen=True)
class ReinforceSettings:
    """The `[reinforce]` section."""

    learning_rate: float = setting(0.01, above=0.0, doc="Adam learning rate")
    discount: float = setting(0.95, low=0.0, high=1.0, doc="discount factor of the returns")


class Reinforce(Algorithm[ReinforceSettings]):
    """Policy gradients on one MLP: a generation is an iteration of `episodes` sampled episodes."""

    name = "reinforce"
    Settings = ReinforceSettings
    needs = POLICY_GRADIENT
    config_defaults: ClassVar[dict[str, dict[str, Any]]] = {
        "policy": {"hidden": [5], "activation": "elu"},
        "evaluation": {"episodes": 10},
        "run": {"generations": 1000},
    }

    def __init__(
        self,
        settings: ReinforceSettings,
        representation: ParameterVectors,
        rng: np.random.Generator,
    ):
        super().__init__(settings, representation, rng)
        self.layout = representation.layout
        self.params = glorot_uniform(self.layout, rng)
        self.adam = Adam(representation.n_params, lr=settings.learning_rate)

    def ask(self) -> np.ndarray:
        """The current policy, the one candidate of the iteration."""
        return self.params.astype(self.layout.dtype)[None]

    def tell(self, fitness: np.ndarray, evaluation: "Evaluation | None" = None) -> None:
        """One policy-gradient step from the iteration's recorded episodes."""
        if evaluation is None or not evaluation.trajectories:
            raise ValueError("REINFORCE learns from its recorded episodes: tell it the evaluation")
        if evaluation.failed[0]:
            return  # NaN/inf met: no usable gradient; the session has already warned
        episodes = evaluation.trajectories
        returns = [pg.discounted_returns(e.rewards, self.settings.discount) for e in episodes]
        obs = np.concatenate([e.obs for e in episodes])
        actions = np.concatenate([e.actions for e in episodes])
        if isinstance(self.layout.head, BoxHead):
            actions = self._box_samples(evaluation, obs)
        with np.errstate(over="ignore", invalid="ignore"):  # checked below
            advantages = np.concatenate(pg.normalized_advantages(returns))
            gradient = pg.log_prob_gradient(self.layout, self.params, obs, actions, advantages)
        if not np.isfinite(gradient).all():  # finite returns whose sum or spread overflows
            log.warning("no policy-gradient step this iteration: the returns overflow")
            return
        self.params = self.adam.step(self.params, gradient)

    def _box_samples(self, evaluation: "Evaluation", obs: np.ndarray) -> np.ndarray:
        """The pre-tanh samples u = z + std * eps, eps regenerated from the counter-based noise."""
        head = self.layout.head
        if not isinstance(head, BoxHead):
            raise ValueError("Box samples are regenerated from a sampled Box evaluation")
        eps = gradients.box_noise(head, evaluation)
        return pg.forward(self.layout, self.params, obs).z + head.std * eps

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Parameters, Adam moments and step count, and the RNG state."""
        arrays, meta = super().state()
        adam_arrays, adam_meta = self.adam.state()
        arrays = {
            **arrays,
            "params": self.params,
            **prefixed("adam", adam_arrays),
        }
        return arrays, {**meta, "adam": adam_meta}

    def restore(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Return to a saved state: finite parameters, and Adam's state (`Adam.restore`)."""
        super().restore(arrays, meta)
        self.params = invariants.real_array("params", arrays["params"], self.params.shape)
        self.adam.restore(unprefixed("adam", arrays), meta["adam"])
