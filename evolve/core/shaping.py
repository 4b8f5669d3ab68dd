"""Fitness shaping and ranking: pure functions of a generation's fitness.

Failed candidates (NaN fitness) always rank below every valid one, and ties are broken by index,
so every function here is deterministic.
"""

import numpy as np


def ranking(fitness: np.ndarray) -> np.ndarray:
    """Indices from best to worst; failed (NaN) candidates last, ties broken by index.

    >>> ranking(np.array([1.0, np.nan, 3.0, 1.0])).tolist()
    [2, 0, 3, 1]
    """
    key = np.where(np.isnan(fitness), -np.inf, fitness)
    return np.argsort(-key, kind="stable")


def centered_ranks(fitness: np.ndarray) -> np.ndarray:
    """Ranks scaled to [-0.5, 0.5], best highest (Salimans et al. 2017); NaN ranks lowest.

    Equal values share their average rank, so that a tie (two candidates of a mirrored pair that
    both reach an env's maximum return, say) carries no direction.

    >>> centered_ranks(np.array([3.0, np.nan, 10.0, 5.0])).tolist()
    [-0.16666666666666669, -0.5, 0.5, 0.16666666666666663]
    >>> centered_ranks(np.array([1.0, 2.0, 2.0, np.nan, np.nan])).tolist()
    [0.0, 0.375, 0.375, -0.375, -0.375]
    """
    n = len(fitness)
    order = ranking(fitness)
    key = np.where(np.isnan(fitness), -np.inf, fitness)[order]
    position = np.arange(n - 1, -1, -1, dtype=np.float64)  # the best gets n - 1
    group = np.cumsum(np.concatenate([[True], key[1:] != key[:-1]])) - 1
    ranks = np.empty(n, dtype=np.float64)
    ranks[order] = (np.bincount(group, weights=position) / np.bincount(group))[group]
    return ranks / max(n - 1, 1) - 0.5
