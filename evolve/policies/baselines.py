"""Policies that are not a run's champion: named baselines, and any function of observations.

`evolve evaluate --policy NAME` plays a named baseline; `evolve.evaluate(policy=f)` plays a
function `f` of a batch of raw observations `(n, obs_dim)` returning their `n` actions, such as
a loaded policy file (`evolve.load_policy`).
"""

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from evolve.envs import EnvInfo, registry_id
from evolve.errors import ArgumentError, UsageError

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


class FunctionActor:
    """A function of a batch of raw observations as an actor of one individual."""

    n = 1

    def __init__(self, policy: Callable[[np.ndarray], Any], label: str) -> None:
        self.policy = policy
        self.label = label

    def act(self, obs: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray]:
        """The function's actions for the `(1, E, obs_dim)` observations, and which are finite."""
        episodes = obs.shape[1]
        actions = np.asarray(self.policy(obs[0]))
        if actions.ndim == 0 or actions.shape[0] != episodes:
            raise UsageError(
                f"{self.label} returned actions shaped {actions.shape} for {episodes} "
                f"observations: it must return one action per observation of a batch"
            )
        if actions.dtype.kind in "fc":
            finite = np.isfinite(actions.reshape(episodes, -1)).all(axis=1)
        else:
            finite = np.ones(episodes, dtype=bool)
        return actions[None], finite[None]

    def subset(self, rows: np.ndarray) -> "FunctionActor":
        """The same function (an actor of one individual keeps it while any episode runs)."""
        return self
