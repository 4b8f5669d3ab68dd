"""Action heads for NEAT networks, whose outputs are already activated (e.g. tanh, sigmoid).

A two-action env with one output reads it as the probability of the first action (a threshold at
0.5); n outputs for n actions take the arg-max (`policy.CategoricalHead`); Box actions clip each
output to [-1, 1] and scale it to the bounds.
"""

from typing import Any

import gymnasium as gym
import numpy as np

from evolve.policies import noise
from evolve.policies.heads import ActionHead, CategoricalHead, Description
from evolve.runtime import heads


class ThresholdHead(ActionHead):
    """Discrete(2), one output: the probability of the first action, clipped to [0, 1]."""

    n_outputs = 1
    noise_dims = 1

    def __init__(self, start: int = 0) -> None:
        self.start = start

    def greedy(self, z: np.ndarray) -> np.ndarray:
        """The first action when its probability is at least 0.5."""
        return heads.binary(z, self.start, 0.5)

    def sample(self, z: np.ndarray, key: int, counters: tuple[np.ndarray, ...]) -> np.ndarray:
        """The first action with probability clip(z, 0, 1)."""
        u = noise.uniform(key, *counters)
        return np.where(u < np.clip(z[..., 0], 0.0, 1.0), self.start, self.start + 1).astype(
            np.int64
        )

    def describe(self) -> Description:
        """A binary head at threshold 0.5."""
        return {"kind": "binary", "start": self.start, "threshold": 0.5}, {}


class UnitBoxHead(ActionHead):
    """Box(k), k outputs: clip(z, -1, 1) scaled to [low, high]; sampling adds Gaussian noise first."""

    def __init__(self, low: np.ndarray, high: np.ndarray, std: float) -> None:
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)
        self.n_outputs = self.noise_dims = int(self.low.size)
        self.std = std

    def _scale(self, z: np.ndarray) -> np.ndarray:
        return heads.unit_box(z, self.low, self.high)

    def greedy(self, z: np.ndarray) -> np.ndarray:
        """The outputs scaled to the bounds."""
        return self._scale(z)

    def sample(self, z: np.ndarray, key: int, counters: tuple[np.ndarray, ...]) -> np.ndarray:
        """The outputs plus std * N(0, 1), scaled to the bounds."""
        dims = np.arange(self.n_outputs).reshape((1,) * z[..., 0].ndim + (-1,))
        return self._scale(
            z + self.std * noise.normal(key, *(c[..., None] for c in counters), dims)
        )

    def describe(self) -> Description:
        """A unit box head, with its float64 bounds."""
        return {"kind": "unit_box"}, {"action_low": self.low, "action_high": self.high}


def allowed_outputs(space: gym.spaces.Space[Any]) -> tuple[int, ...]:
    """Output counts a NEAT network may have for this action space, preferred first."""
    if isinstance(space, gym.spaces.Discrete):
        return (2, 1) if int(space.n) == 2 else (int(space.n),)
    if not isinstance(space, gym.spaces.Box):
        raise ValueError(f"NEAT networks cannot act in {space}")
    return (int(np.prod(space.shape)),)


def neat_head(space: gym.spaces.Space[Any], n_outputs: int, action_std: float) -> ActionHead:
    """The head reading `n_outputs` NEAT outputs as actions of `space`."""
    if isinstance(space, gym.spaces.Discrete):
        start = int(space.start)
        return ThresholdHead(start) if n_outputs == 1 else CategoricalHead(n_outputs, start)
    if not isinstance(space, gym.spaces.Box):
        raise ValueError(f"NEAT networks cannot act in {space}")
    return UnitBoxHead(space.low, space.high, action_std)
