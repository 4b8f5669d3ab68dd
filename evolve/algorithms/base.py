"""The algorithm interface: `ask` for candidates, `tell` their fitness.

Bookkeeping (generation counter, best-so-far, step totals, history, reporting) lives in the session,
once for every algorithm; an algorithm only proposes and learns.
"""

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np


class Algorithm(ABC):
    """A population-based optimiser over flat float32 parameter vectors."""

    name: ClassVar[str]
    Settings: ClassVar[type[Any]]

    def __init__(self, settings: Any, n_params: int, rng: np.random.Generator) -> None:
        self.settings = settings
        self.n_params = n_params
        self.rng = rng

    @abstractmethod
    def ask(self) -> np.ndarray:
        """Candidates to evaluate: `(P, n_params)` float32."""

    @abstractmethod
    def tell(self, fitness: np.ndarray) -> None:
        """Learn from the candidates' fitness `(P,)`; NaN marks a failed candidate."""

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Everything the next `ask` depends on: arrays, and JSON-able metadata (the RNG state)."""
        return {}, {"rng": self.rng.bit_generator.state}

    def restore(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Return to a saved `state()`."""
        self.rng.bit_generator.state = meta["rng"]


def ranking(fitness: np.ndarray) -> np.ndarray:
    """Indices from best to worst; failed (NaN) candidates last, ties broken by index.

    >>> ranking(np.array([1.0, np.nan, 3.0, 1.0])).tolist()
    [2, 0, 3, 1]
    """
    key = np.where(np.isnan(fitness), -np.inf, fitness)
    return np.argsort(-key, kind="stable")
