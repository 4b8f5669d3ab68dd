"""Observation normalisation: running statistics of training rollouts, and the filter they give.

Every policy of an evaluation sees `clip((obs - mean) / std)` of the statistics so far, computed
in float64 (observations of 1e200, or of 1e8 +- 1, are finite and distinct there, not in float32)
and cast to float32 for the policy.

The statistics are count, mean and M2 (the sum of squared deviations), float64, and they are
merged, never summed raw: a sum of squares of 1e8 +- 1 loses the 1 (and one of 1e200 overflows).
While a worker plays, each episode adds up its observations' deviations from its own first
observation (a shift that keeps them small); an individual's episodes are merged into its
`Moments` in episode order, the session merges the individuals in population order, and then
the generation into the running statistics, each time with Chan et al.'s pairwise update
(`merged`). Every merge is of whole groups in a fixed order, so the statistics are the same bits
for any workers, chunking and backend. Equal means merge to exactly that mean, so a constant
coordinate keeps M2 = 0 at any magnitude; a coordinate whose spread exceeds about 1e154 has an
M2 beyond float64: it becomes inf, and the coordinate is filtered to 0, as a constant one is.
A generation plays with the filter of the statistics before it (ARS V2's rule); generation 0
plays with the identity.

>>> stats = ObsStats.empty(2)
>>> stats.add(Moments(np.array([4]), np.array([[1.0, 2.0]]), np.array([[2.0, 4.0]])))
>>> stats.mean.tolist(), stats.m2.tolist(), stats.count
([1.0, 2.0], [2.0, 4.0], 4)
"""

from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from evolve import invariants
from evolve.runtime.observations import normalized

MIN_STD = 1e-7
"""Below this std a coordinate is treated as constant and filtered to 0, as ARS's filter does
(it sets such stds to infinity), rather than blown up by a near-zero division."""


@dataclass(frozen=True)
class Moments:
    """Groups of observations: counts `(...,)`, means and M2s `(..., d)`, float64.

    A group of no observation has count 0, and its mean and M2 are 0.
    """

    count: np.ndarray
    mean: np.ndarray
    m2: np.ndarray

    def __getitem__(self, rows: slice | int | np.ndarray) -> "Moments":
        """Some of the groups (the leading axis)."""
        return Moments(self.count[rows], self.mean[rows], self.m2[rows])


def merged(a: Moments, b: Moments) -> Moments:
    """Each group of `a` with the same group of `b`: Chan et al.'s pairwise update.

    n = n_a + n_b, delta = mean_b - mean_a, mean = mean_a + delta n_b / n,
    M2 = M2_a + M2_b + delta^2 n_a n_b / n; where one side is empty, the other exactly.

    >>> one = Moments(np.array([2]), np.array([[1.0]]), np.array([[2.0]]))  # 0 and 2
    >>> two = Moments(np.array([1]), np.array([[4.0]]), np.array([[0.0]]))  # 4
    >>> both = merged(one, two)
    >>> both.count.tolist(), both.mean.tolist(), both.m2.tolist()
    ([3], [[2.0]], [[8.0]])
    """
    n = a.count + b.count
    na, nb = a.count[..., None], b.count[..., None]
    total = np.maximum(n, 1)[..., None]
    with np.errstate(over="ignore", invalid="ignore"):  # a spread beyond float64: M2 = inf
        delta = b.mean - a.mean
        mean = a.mean + delta * (nb / total)
        m2 = a.m2 + b.m2 + delta * delta * (na * nb / total)
    mean = np.where(na == 0, b.mean, np.where(nb == 0, a.mean, mean))
    m2 = np.where(na == 0, b.m2, np.where(nb == 0, a.m2, m2))
    return Moments(n, mean, m2)


@dataclass(frozen=True)
class ObsFilter:
    """`(obs - mean) / std`, then clipped to +-`clip` (0: not clipped).

    Computed in the dtype of `mean` and `std`: float64 (`ObsStats.filter`), or float32 for the
    filter of a champion saved before evolve kept it in float64, which plays as it was evolved.
    """

    mean: np.ndarray
    std: np.ndarray
    clip: float = 0.0
    KEYS: ClassVar[tuple[str, ...]] = ("obs_mean", "obs_std", "obs_clip")  # its champion arrays

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The filtered observations (float32, a new array)."""
        return normalized(obs, self.mean, self.std, self.clip)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The filter as champion-file arrays."""
        return {"obs_mean": self.mean, "obs_std": self.std, "obs_clip": np.array(self.clip)}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], obs_dim: int) -> "ObsFilter":
        """The filter saved with a champion; `invariants.BadState` naming a missing or bad array.

        The mean must be finite, the std > 0 (an infinite std filters its coordinate to 0), each
        `obs_dim` values of one dtype, float64 or float32 (saved before evolve kept the filter in
        float64), and the clip a number >= 0.
        """
        missing = [key for key in cls.KEYS if key not in arrays]
        if missing:
            raise invariants.BadState(f"{missing[0]} is missing")
        dtype = arrays["obs_mean"].dtype
        for key in ("obs_mean", "obs_std"):
            if arrays[key].dtype != dtype or dtype not in (np.float32, np.float64):
                raise invariants.BadState(
                    f"{key} holds {arrays[key].dtype} values, where obs_mean and obs_std hold "
                    "float64 (or float32) values both"
                )
        shape = (obs_dim,)
        mean = invariants.real_array("obs_mean", arrays["obs_mean"], shape)
        std = invariants.real_array("obs_std", arrays["obs_std"], shape, above=0.0, finite=False)
        clip = invariants.real_array("obs_clip", arrays["obs_clip"], (), low=0.0)
        return cls(mean.astype(dtype), std.astype(dtype), float(clip))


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

    def add(self, moments: Moments) -> None:
        """Merge the moments of a generation's individuals `(P,)`, `(P, d)`, in row order."""
        generation = moments[0]
        for row in range(1, len(moments.count)):
            generation = merged(generation, moments[row])
        total = merged(Moments(np.array(self.count), self.mean, self.m2), generation)
        self.count, self.mean, self.m2 = int(total.count), total.mean, total.m2

    def filter(self, clip: float) -> ObsFilter:
        """The float64 filter of these statistics (the identity before two observations)."""
        if self.count < 2:
            return ObsFilter(np.zeros_like(self.mean), np.ones_like(self.mean), clip)
        std = np.sqrt(self.variance)
        std[std < MIN_STD] = np.inf
        return ObsFilter(self.mean.copy(), std, clip)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The statistics as checkpoint arrays."""
        return {"count": np.array(self.count, dtype=np.int64), "mean": self.mean, "m2": self.m2}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], obs_dim: int) -> "ObsStats":
        """Statistics saved by `to_arrays`; `invariants.BadState` naming an array that is not.

        The count must be one integer >= 0, the mean finite and M2 >= 0 (inf where a spread is
        beyond float64, never NaN), each `obs_dim` values.
        """
        return cls(
            invariants.count_array("count", arrays["count"]),
            invariants.real_array("mean", arrays["mean"], (obs_dim,)),
            invariants.real_array("m2", arrays["m2"], (obs_dim,), low=0.0, finite=False),
        )
