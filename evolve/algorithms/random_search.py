"""Random search: every generation, a fresh population drawn from N(0, init_std); the baseline."""

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from evolve import invariants
from evolve.config.fields import setting
from evolve.core.algorithm import Algorithm

if TYPE_CHECKING:
    from evolve.evaluation import Evaluation
from evolve.policies.vectors import ParameterVectors


@dataclass(frozen=True)
class RandomSettings:
    """The `[random]` section."""

    pop_size: int = setting(100, low=1, doc="candidates per generation")
    init_std: float = setting(1.0, low=0.0, doc="std of the Gaussian the parameters are drawn from")


class RandomSearch(Algorithm[RandomSettings]):
    """Brute-force random search over parameter vectors; the session keeps the best found."""

    name = "random"
    Settings = RandomSettings

    def __init__(
        self, settings: RandomSettings, representation: ParameterVectors, rng: np.random.Generator
    ) -> None:
        super().__init__(settings, representation, rng)
        self.n_params, self.dtype = representation.n_params, representation.dtype
        self.population = self._draw()

    def _draw(self) -> np.ndarray:
        shape = (self.settings.pop_size, self.n_params)
        return (self.settings.init_std * self.rng.standard_normal(shape)).astype(self.dtype)

    def ask(self) -> np.ndarray:
        """The random population of this generation."""
        return self.population

    def tell(self, fitness: np.ndarray, evaluation: "Evaluation | None" = None) -> None:
        """Nothing to learn: draw the next generation, independent of this one."""
        self.population = self._draw()

    def state(self) -> tuple[dict[str, np.ndarray], dict]:
        """The current population and the RNG state."""
        arrays, meta = super().state()
        return {**arrays, "population": self.population}, meta

    def restore(self, arrays: dict[str, np.ndarray], meta: dict) -> None:
        """Return to a saved population (of finite parameters) and RNG state."""
        super().restore(arrays, meta)
        shape = self.population.shape
        population = invariants.real_array("population", arrays["population"], shape)
        self.population = population.astype(self.dtype)
