"""A resolved config's algorithm: its class, what its candidates are, and a fresh instance of it."""

from typing import Any

from evolve.config import Config
from evolve.core import seeding
from evolve.core.algorithm import Algorithm
from evolve.core.registry import ALGORITHMS
from evolve.envs import EnvInfo
from evolve.evaluation import Setup
from evolve.policies.base import Representation


def algorithm_class(cfg: Config) -> type[Algorithm[Any]]:
    """The class of `run.algorithm`; `UsageError` naming the known ones if none is registered."""
    return ALGORITHMS.get_class(cfg.run.algorithm)


def representation(cfg: Config, info: EnvInfo) -> Representation[Any]:
    """What the algorithm's candidates are, on this env."""
    return algorithm_class(cfg).representation_for(cfg.algorithm, cfg.policy, info)


def setup_for(cfg: Config, info: EnvInfo) -> Setup:
    """What every worker of a run of `cfg` builds: the env, and the candidates' representation."""
    return Setup(
        info, cfg.env.max_episode_steps, cfg.evaluation.vector_env, representation(cfg, info)
    )


def new_algorithm(cfg: Config, representation: Representation[Any]) -> Algorithm[Any]:
    """A fresh instance of the algorithm, seeded as a run of `cfg` is."""
    rng = seeding.algorithm_generator(cfg.run.seed)
    return algorithm_class(cfg)(cfg.algorithm, representation, rng)
