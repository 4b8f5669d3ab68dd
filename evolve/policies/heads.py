"""Action heads: how a network's outputs `z` become env actions, greedy or sampled.

`Discrete(2)` has one sigmoid unit giving the probability of the first action (the classic
CartPole design); `Discrete(n)` a softmax; `Box` a tanh scaled to the bounds. Sampling draws its
noise from `evolve.policies.noise`, a pure function of (key, individual, episode, step), so a
sampled action never depends on how the population was chunked.
"""

from typing import Any

import gymnasium as gym
import numpy as np

from evolve.policies import noise
from evolve.runtime import heads

Description = tuple[dict[str, Any], dict[str, np.ndarray]]
"""A head as a policy file holds it: its JSON record (`kind` and numbers), and its arrays."""


class ActionHead:
    """Turns the network's outputs `z` (..., n_outputs) into env actions."""

    n_outputs: int

    def greedy(self, z: np.ndarray) -> np.ndarray:
        """The most likely action."""
        raise NotImplementedError

    def sample(self, z: np.ndarray, key: int, counters: tuple[np.ndarray, ...]) -> np.ndarray:
        """A sampled action; the noise is a function of (key, counters) only."""
        raise NotImplementedError

    def describe(self) -> Description:
        """The head for a policy file (`evolve.runtime.policyfile` reads it)."""
        raise NotImplementedError


class BinaryHead(ActionHead):
    """Discrete(2): one sigmoid unit giving the probability of the first action (the CartPole classic)."""

    n_outputs = 1

    def __init__(self, start: int = 0) -> None:
        self.start = start

    def greedy(self, z: np.ndarray) -> np.ndarray:
        """First action when its probability sigmoid(z) >= 0.5, i.e. z >= 0."""
        return heads.binary(z, self.start, 0.0)

    def describe(self) -> Description:
        """A binary head at threshold 0."""
        return {"kind": "binary", "start": self.start, "threshold": 0.0}, {}

    def sample(self, z: np.ndarray, key: int, counters: tuple[np.ndarray, ...]) -> np.ndarray:
        """First action with probability sigmoid(z)."""
        p_first = 1.0 / (1.0 + np.exp(-z[..., 0].astype(np.float64)))
        u = noise.uniform(key, *counters)
        return np.where(u < p_first, self.start, self.start + 1).astype(np.int64)


class CategoricalHead(ActionHead):
    """Discrete(n): softmax over n outputs."""

    def __init__(self, n: int, start: int = 0) -> None:
        self.n_outputs = n
        self.start = start

    def greedy(self, z: np.ndarray) -> np.ndarray:
        """The arg-max output."""
        return heads.categorical(z, self.start)

    def describe(self) -> Description:
        """An arg-max head."""
        return {"kind": "categorical", "start": self.start, "n": self.n_outputs}, {}

    def sample(self, z: np.ndarray, key: int, counters: tuple[np.ndarray, ...]) -> np.ndarray:
        """Inverse-CDF sampling of the softmax."""
        z64 = z.astype(np.float64)
        p = np.exp(z64 - z64.max(axis=-1, keepdims=True))
        cdf = np.cumsum(p, axis=-1)
        u = noise.uniform(key, *counters)[..., None] * cdf[..., -1:]
        index = np.minimum((cdf <= u).sum(axis=-1), self.n_outputs - 1)
        return self.start + index.astype(np.int64)


#: `[policy] box_actions` -> the head's kind in a policy file.
BOX_KINDS = {"tanh": "squashed_box", "clip": "clipped_box", "raw": "raw_box"}


class BoxHead(ActionHead):
    """Box(k,): k outputs squashed by tanh and scaled to the bounds, clipped to them, or as they are.

    With `actions="clip"` the outputs are the actions themselves, clipped (ARS's linear
    policies); with "raw" they are handed to the env unclipped, as the ARS reference code hands
    M x to a MuJoCo env (which clamps its controls itself). Sampling adds Gaussian noise before
    the tanh or the clip. `std` is one for every dimension, or a `(k,)` array of one per
    dimension (PPO's learned std).
    """

    def __init__(
        self, low: np.ndarray, high: np.ndarray, std: float | np.ndarray, actions: str = "tanh"
    ) -> None:
        if actions not in BOX_KINDS:
            raise ValueError(f"box actions {actions!r}: one of {', '.join(BOX_KINDS)}")
        self.low = np.asarray(low, dtype=np.float32)
        self.high = np.asarray(high, dtype=np.float32)
        self.n_outputs = int(self.low.size)
        self.std = std
        self.actions = actions
        self._range = self.high - self.low

    def _scale(self, z: np.ndarray) -> np.ndarray:
        """Actions low + (tanh(z) + 1) / 2 * (high - low), clip(z, low, high) or z; float32."""
        if self.actions == "clip":
            return heads.clipped_box(z, self.low, self.high)
        if self.actions == "raw":
            return heads.raw_box(z)
        return heads.squashed_box(z, self.low, self._range)

    def greedy(self, z: np.ndarray) -> np.ndarray:
        """tanh(z) scaled from [-1, 1] to [low, high], z clipped to them, or z."""
        return self._scale(z)

    def sample(self, z: np.ndarray, key: int, counters: tuple[np.ndarray, ...]) -> np.ndarray:
        """tanh(z + std * N(0, 1)) scaled to the bounds, z + std * N(0, 1) clipped, or not."""
        dims = np.arange(self.n_outputs).reshape((1,) * z[..., 0].ndim + (-1,))
        eps = noise.normal(key, *(c[..., None] for c in counters), dims)
        return self._scale((z + self.std * eps).astype(np.float32))

    def describe(self) -> Description:
        """A tanh-squashed, clipped or raw box head, with its float32 bounds."""
        return {"kind": BOX_KINDS[self.actions]}, {"action_low": self.low, "action_high": self.high}


def for_space(
    space: gym.spaces.Space[Any], action_std: float, box_actions: str = "tanh"
) -> ActionHead:
    """The head matching an action space (`Discrete` or a bounded flat `Box`).

    `box_actions` is `[policy] box_actions`: `tanh`, `clip` or `raw`.
    """
    if isinstance(space, gym.spaces.Discrete):
        n, start = int(space.n), int(space.start)
        return BinaryHead(start) if n == 2 else CategoricalHead(n, start)
    if not isinstance(space, gym.spaces.Box):
        raise ValueError(f"no action head for {space}")
    return BoxHead(space.low, space.high, action_std, box_actions)
