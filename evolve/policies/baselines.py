"""Hand-written baseline policies, named for `evolve evaluate --policy NAME`."""

import gymnasium as gym
import numpy as np

from evolve.envs import EnvInfo, registry_id
from evolve.errors import ArgumentError

CARTPOLE_ENTRY = "gymnasium.envs.classic_control.cartpole:CartPoleEnv"


class BasicCartPole:
    """The rule from the classic introduction to RL: push left when the pole leans left, else right."""

    def __init__(self, n: int = 1) -> None:
        self.n = n

    def act(self, obs: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray]:
        """Action 0 (left) when the pole angle obs[2] is negative, else 1 (right)."""
        actions = np.where(obs[..., 2] < 0, 0, 1).astype(np.int64)
        return actions, np.ones(obs.shape[:2], dtype=bool)

    def subset(self, rows: np.ndarray) -> "BasicCartPole":
        """The same rule for fewer rows."""
        return BasicCartPole(len(rows))


BASELINES = {"basic": BasicCartPole}


def baseline(name: str, info: EnvInfo) -> BasicCartPole:
    """The named baseline, checked against the env it is asked to play."""
    if name not in BASELINES:
        raise ArgumentError("policy", name, f"unknown baseline (known: {', '.join(BASELINES)})")
    if gym.spec(registry_id(info.id)).entry_point != CARTPOLE_ENTRY:
        raise ArgumentError("policy", name, f"the basic policy plays CartPole only, not {info.id}")
    return BASELINES[name]()
