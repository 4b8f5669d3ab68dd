"""The episode starts a generation's candidates play: which share them, and their seeds.

`evaluation.starts` (its default the algorithm's `Algorithm.starts`) says which candidates share
starts: "shared", all of them (common random numbers: the same E seeds for every candidate, as
every run played before the key existed); "pairs", each mirrored pair (`Algorithm.start_groups`
says which candidates form one); "own", each candidate. The centre of a distribution-based method
(`Algorithm.center`), evaluated beside the candidates, plays the shared starts under "shared",
and under "pairs" and "own" a start group of its own, the one after the candidates' last: its
fitness, which alone decides the champion, is then measured on starts no candidate learnt from.

Seeds derive from (run seed, generation, start group, episode index) (`seeding`), so they do not
depend on the chunking, the workers, the backend or a resume.

>>> groups(Algorithm, "own", 3, centre=True).tolist()
[0, 1, 2, 3]
>>> groups(Algorithm, "shared", 3, centre=True).tolist()
[0, 0, 0, 0]
"""

from typing import TYPE_CHECKING, Any

import numpy as np

from evolve.core import seeding
from evolve.core.algorithm import Algorithm

if TYPE_CHECKING:
    from evolve.config import Config
    from evolve.evaluation.rollout import Seeds


def groups(algorithm: type[Algorithm[Any]], starts: str, asked: int, centre: bool) -> np.ndarray:
    """The start group of each of the `asked` candidates, then of the centre if there is one."""
    own = algorithm.start_groups(starts, asked)
    if not centre:
        return own
    last = 0 if starts == "shared" else int(own.max(initial=-1)) + 1
    return np.append(own, last)


def training_seeds(
    config: "Config", algorithm: type[Algorithm[Any]], generation: int, asked: int, centre: bool
) -> "Seeds":
    """The env reset seeds of a generation's training episodes.

    Returns:
        E seeds every candidate plays under "shared"; otherwise a `(asked [+ 1], E)` array, row
        i the seeds of candidate i (the last row the centre's, if there is one).
    """
    run_seed, starts, episodes = (
        config.run.seed,
        config.evaluation.starts,
        config.evaluation.episodes,
    )
    if starts == "shared":
        return seeding.training_episode_seeds(run_seed, generation, episodes)
    rows = groups(algorithm, starts, asked, centre).tolist()
    return seeding.grouped_episode_seeds(run_seed, generation, rows, episodes)
