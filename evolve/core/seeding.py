"""Every random stream of a run, derived from the run seed through `numpy.random.SeedSequence`.

Each stream has its own spawn-key prefix, so training episodes, held-out episodes, `evaluate`
episodes, algorithm randomness and action sampling never share seeds. Training episode seeds
depend only on (run seed, generation, episode index) where every candidate of a generation meets
the same episodes (common random numbers, `evaluation.starts = "shared"`), and on (run seed,
generation, start group, episode index) where groups of candidates play their own
(`grouped_episode_seeds`): whatever the chunking or the worker count either way.

>>> training_episode_seeds(0, 0, 3) == training_episode_seeds(0, 0, 3)
True
>>> training_episode_seeds(0, 0, 3) != heldout_episode_seeds(0, 0, 3)
True
>>> grouped_episode_seeds(0, 0, [0, 0, 1], 2).shape
(3, 2)
"""

from collections.abc import Sequence

import numpy as np

_TRAINING, _HELDOUT, _EVALUATE, _ALGORITHM, _SAMPLING, _GROUPED = range(6)


def _seed_int(run_seed: int, *key: int) -> int:
    """A 63-bit integer from the SeedSequence of (run_seed, key)."""
    words = np.random.SeedSequence(run_seed, spawn_key=key).generate_state(2, np.uint64)
    return int(words[0] >> np.uint64(1))


def _episode_seeds(
    run_seed: int, stream: int, generation: int, episodes: int, *group: int
) -> list[int]:
    return [_seed_int(run_seed, stream, generation, *group, index) for index in range(episodes)]


def training_episode_seeds(run_seed: int, generation: int, episodes: int) -> list[int]:
    """Env reset seeds for a generation's training episodes."""
    return _episode_seeds(run_seed, _TRAINING, generation, episodes)


def grouped_episode_seeds(
    run_seed: int, generation: int, groups: Sequence[int], episodes: int
) -> np.ndarray:
    """Env reset seeds for a generation's training episodes, played by start groups.

    Returns `(len(groups), episodes)` int64: row i holds the seeds of start group `groups[i]`,
    so candidates of one group play the same starts, and those of two groups different ones.
    """
    rows = {g: _episode_seeds(run_seed, _GROUPED, generation, episodes, g) for g in set(groups)}
    return np.array([rows[g] for g in groups], dtype=np.int64).reshape(len(groups), episodes)


def heldout_episode_seeds(run_seed: int, generation: int, episodes: int) -> list[int]:
    """Env reset seeds for the champion's held-out evaluation at a generation; never used in training."""
    return _episode_seeds(run_seed, _HELDOUT, generation, episodes)


def evaluate_episode_seeds(seed: int, episodes: int) -> list[int]:
    """Env reset seeds for `evolve evaluate --seed SEED`."""
    return _episode_seeds(seed, _EVALUATE, 0, episodes)


def sampling_key(run_seed: int, generation: int, purpose: int = 0) -> int:
    """Key of the counter-based noise used to sample stochastic actions in one evaluation."""
    return _seed_int(run_seed, _SAMPLING, generation, purpose)


def algorithm_generator(run_seed: int) -> np.random.Generator:
    """The algorithm's own generator (selection, mutation, initialisation)."""
    return np.random.Generator(
        np.random.PCG64(np.random.SeedSequence(run_seed, spawn_key=(_ALGORITHM,)))
    )
