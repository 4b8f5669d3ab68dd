"""The algorithm registry: name -> class. Config sections and contract tests are built from it."""

from evolve.algorithms.base import Algorithm
from evolve.algorithms.ga import GeneticAlgorithm
from evolve.algorithms.neat import NEAT
from evolve.algorithms.random_search import RandomSearch
from evolve.algorithms.reinforce import Reinforce

ALGORITHMS: dict[str, type[Algorithm]] = {
    cls.name: cls for cls in (GeneticAlgorithm, NEAT, RandomSearch, Reinforce)
}

__all__ = ["ALGORITHMS", "Algorithm"]
