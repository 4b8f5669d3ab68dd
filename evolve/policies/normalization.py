"""Observation normalisation: running statistics of training rollouts, and the filter they give.

Every policy of an evaluation sees `clip((obs - mean) / std)` of the statistics so far.

Workers add up each individual's observations (count, sum, sum of squares, float64, step by step)
while they play; the session stacks the individuals in population order, sums them, and merges
the generation into the running statistics with Chan et al.'s pairwise update. Each individual's
sums are computed by the same additions whatever chunk it is played in, and the population's are
summed in one fixed order, so the statistics are identical for any workers and backend. A
generation plays with the filter of the statistics before it (ARS V2's rule); generation 0 plays
with the identity.

>>> stats = ObsStats.empty(2)
>>> stats.add(np.array([4]), np.array([[4.0, 8.0]]), np.array([[6.0, 20.0]]))
>>> stats.mean.tolist(), stats.m2.tolist(), stats.count
([1.0, 2.0], [2.0, 4.0], 4)
"""

from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from evolve import invariants

MIN_STD = 1e-7
"""Below this std a coordinate is treated as constant and filtered to 0, as ARS's filter does
(it sets such stds to infinity), rather than blown up by a near-zero division."""


@dataclass(frozen=True)
class ObsFilter:
    """`(obs - mean) / std`, then clipped to +-`clip` (0: not clipped)."""

    mean: np.ndarray
    std: np.ndarray
    clip: float = 0.0
    KEYS: ClassVar[tuple[str, ...]] = ("obs_mean", "obs_std", "obs_clip")  # its champion arrays

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The filtered observations (float32, a new array)."""
        z = (obs - self.mean) / self.std
        if self.clip > 0:
            np.clip(z, -self.clip, self.clip, out=z)
        return z.astype(np.float32, copy=False)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The filter as champion-file arrays."""
        return {"obs_mean": self.mean, "obs_std": self.std, "obs_clip": np.array(self.clip)}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], obs_dim: int) -> "ObsFilter":
        """The filter saved with a champion; `invariants.BadState` naming a missing or bad array.

        The mean must be finite, the std > 0 (an infinite std filters its coordinate to 0), each
        `obs_dim` float32 values, and the clip a number >= 0.
        """
        missing = [key for key in cls.KEYS if key not in arrays]
        if missing:
            raise invariants.BadState(f"{missing[0]} is missing")
        shape = (obs_dim,)
        for key in ("obs_mean", "obs_std"):
            if arrays[key].dtype != np.float32:
                raise invariants.BadState(f"{key} holds {arrays[key].dtype} values, not float32")
        mean = invariants.real_array("obs_mean", arrays["obs_mean"], shape)
        std = invariants.real_array("obs_std", arrays["obs_std"], shape, above=0.0, finite=False)
        clip = invariants.real_array("obs_clip", arrays["obs_clip"], (), low=0.0)
        return cls(mean.astype(np.float32), std.astype(np.float32), float(clip))


@dataclass
class ObsStats:
    """Running count, mean and sum of squared deviations (M2) of observations, float64."""

    count: int
    mean: np.ndarray
    m2: np.ndarray

    @classmethod
    def empty(cls, obs_dim: int) -> "ObsStats":
        """No observation seen yet."""
        return cls(0, np.zeros(obs_dim), np.zeros(obs_dim))

    @property
    def variance(self) -> np.ndarray:
        """The sample variance, M2 / (count - 1) (0 before two observations)."""
        return self.m2 / (self.count - 1) if self.count > 1 else np.zeros_like(self.m2)

    def add(self, counts: np.ndarray, sums: np.ndarray, squares: np.ndarray) -> None:
        """Merge per-individual sums `(P,)`, `(P, d)`, `(P, d)`, summed in row order."""
        n = int(counts.sum())
        if n == 0:
            return
        total = sums.sum(axis=0)
        batch_mean = total / n
        batch_m2 = np.maximum(squares.sum(axis=0) - total * batch_mean, 0.0)
        before = self.count
        self.count = before + n
        delta = batch_mean - self.mean
        self.mean = self.mean + delta * (n / self.count)
        self.m2 = self.m2 + batch_m2 + delta * delta * (before * n / self.count)

    def filter(self, clip: float) -> ObsFilter:
        """The filter of these statistics (the identity before two observations)."""
        if self.count < 2:
            return ObsFilter(
                np.zeros_like(self.mean, np.float32), np.ones_like(self.mean, np.float32), clip
            )
        std = np.sqrt(self.variance)
        std[std < MIN_STD] = np.inf
        return ObsFilter(self.mean.astype(np.float32), std.astype(np.float32), clip)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The statistics as checkpoint arrays."""
        return {"count": np.array(self.count, dtype=np.int64), "mean": self.mean, "m2": self.m2}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], obs_dim: int) -> "ObsStats":
        """Statistics saved by `to_arrays`; `invariants.BadState` naming an array that is not.

        The count must be one integer >= 0, the mean finite and M2 finite and >= 0, each
        `obs_dim` values.
        """
        return cls(
            invariants.count_array("count", arrays["count"]),
            invariants.real_array("mean", arrays["mean"], (obs_dim,)),
            invariants.real_array("m2", arrays["m2"], (obs_dim,), low=0.0),
        )
