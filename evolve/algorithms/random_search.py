"""Random search: every generation, a fresh population drawn from N(0, init_std); the baseline."""

from dataclasses import dataclass

import numpy as np

from evolve.algorithms.base import Algorithm
from evolve.settings import setting


@dataclass(frozen=True)
class RandomSettings:
    """The `[random]` section."""

    pop_size: int = setting(100, low=1, doc="candidates per generation")
    init_std: float = setting(1.0, low=0.0, doc="std of the Gaussian the parameters are drawn from")


class RandomSearch(Algorithm):
    """Brute-force random search over parameter vectors; the session keeps the best found."""

    name = "random"
    Settings = RandomSettings

    def ask(self) -> np.ndarray:
        """A fresh random population."""
        s = self.settings
        shape = (s.pop_size, self.n_params)
        return (s.init_std * self.rng.standard_normal(shape)).astype(np.float32)

    def tell(self, fitness: np.ndarray, evaluation: object = None) -> None:
        """Nothing to learn: each generation is independent."""
