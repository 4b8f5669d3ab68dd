"""A genetic algorithm over parameter vectors, in the style of Such et al.'s deep GA.

Each generation keeps the `elite` best unchanged, and breeds the rest from parents chosen by
truncation selection (uniformly among the best `truncation` fraction) or by tournaments, with
optional uniform crossover and Gaussian mutation. Failed candidates rank below every valid one.
"""

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from evolve import invariants
from evolve.config.fields import setting
from evolve.core.algorithm import Algorithm
from evolve.core.shaping import ranking
from evolve.policies.vectors import ParameterVectors

if TYPE_CHECKING:
    from evolve.evaluation import Evaluation


@dataclass(frozen=True)
class GASettings:
    """The `[ga]` section."""

    pop_size: int = setting(100, low=2, doc="individuals per generation")
    elite: int = setting(1, low=0, doc="best individuals copied unchanged into the next generation")
    selection: str = setting(
        "truncation", choices=("truncation", "tournament"), doc="parent selection"
    )
    truncation: float = setting(0.2, above=0.0, high=1.0, doc="fraction of the best that breed")
    tournament_size: int = setting(5, low=1, doc="entrants per tournament (selection = tournament)")
    sigma: float = setting(0.1, low=0.0, doc="std of the Gaussian mutation")
    crossover: float = setting(0.0, low=0.0, high=1.0, doc="probability a child has two parents")
    init_std: float = setting(1.0, low=0.0, doc="std of the initial population's parameters")

    @property
    def parents(self) -> int:
        """How many of the best breed under truncation selection (at least one)."""
        return max(1, round(self.truncation * self.pop_size))

    def check(self) -> list[tuple[str, str]]:
        """Cross-field problems as (key, message); the message names the other key involved."""
        problems = []
        if self.elite >= self.pop_size:
            problems.append(("elite", f"must be less than pop_size ({self.pop_size})"))
        if self.selection == "tournament" and self.tournament_size > self.pop_size:
            problems.append(("tournament_size", f"must be at most pop_size ({self.pop_size})"))
        return problems


class GeneticAlgorithm(Algorithm[GASettings]):
    """Truncation or tournament selection, elitism, crossover, Gaussian mutation."""

    name = "ga"
    Settings = GASettings

    def __init__(
        self, settings: GASettings, representation: ParameterVectors, rng: np.random.Generator
    ) -> None:
        super().__init__(settings, representation, rng)
        self.n_params, self.dtype = representation.n_params, representation.dtype
        shape = (settings.pop_size, self.n_params)
        self.population = (settings.init_std * rng.standard_normal(shape)).astype(self.dtype)

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The population and the RNG state."""
        arrays, meta = super().state()
        return {**arrays, "population": self.population}, meta

    def restore(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Return to a saved population (of finite parameters) and RNG state."""
        super().restore(arrays, meta)
        shape = self.population.shape
        population = invariants.real_array("population", arrays["population"], shape)
        self.population = population.astype(self.dtype)

    def ask(self) -> np.ndarray:
        """The current population."""
        return self.population

    def _parents(self, fitness: np.ndarray, order: np.ndarray, n: int) -> np.ndarray:
        s = self.settings
        if s.selection == "truncation":
            n_valid = int(np.isfinite(fitness).sum()) or len(order)
            pool = order[: min(s.parents, n_valid)]
            return pool[self.rng.integers(len(pool), size=n)]
        entrants = self.rng.integers(s.pop_size, size=(n, s.tournament_size))
        rank = np.empty(s.pop_size, dtype=np.int64)
        rank[order] = np.arange(s.pop_size)
        winners = np.argmin(rank[entrants], axis=1)
        return entrants[np.arange(n), winners]

    def tell(self, fitness: np.ndarray, evaluation: "Evaluation | None" = None) -> None:
        """Breed the next generation from this one's fitness."""
        s = self.settings
        order = ranking(fitness)
        n_children = s.pop_size - s.elite
        children = self.population[self._parents(fitness, order, n_children)]
        if s.crossover > 0:
            mates = self.population[self._parents(fitness, order, n_children)]
            crossed = self.rng.random(n_children) < s.crossover
            genes = self.rng.random((n_children, self.n_params)) < 0.5
            children = np.where(crossed[:, None] & genes, mates, children)
        noise = self.rng.standard_normal((n_children, self.n_params))
        children = (children + s.sigma * noise).astype(self.dtype)
        self.population = np.concatenate([self.population[order[: s.elite]], children])
