"""A run's saved champion, ready to act.

Its actor, the observation filter it was evolved with, and its record (generation, training
fitness, latest held-out return).
"""

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from evolve.core import rundir, store
from evolve.evaluation import Setup
from evolve.policies.base import Actor
from evolve.policies.normalization import ObsFilter


@dataclass
class Champion:
    """The champion of a run.

    Attributes:
        actor: a greedy actor of one individual.
        obs_filter: what it sees of an observation (None: the observation itself).
        meta: its record: `generation`, `fitness`, `eval_return`, `env`, `algorithm`.
    """

    actor: Actor
    obs_filter: ObsFilter | None
    meta: dict[str, Any]

    def act(self, obs: np.ndarray, step: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Greedy actions `(n, ...)` for raw observations `(n, obs_dim)`, and which are finite."""
        seen = np.asarray(obs, dtype=np.float32)[None]
        if self.obs_filter is not None:
            seen = self.obs_filter(seen)
        actions, finite = self.actor.act(seen, step)
        return actions[0], finite[0]


def load(run_dir: Path, setup: Setup) -> Champion:
    """The saved champion of a run; `UsageError` naming the file if there is none or it is bad."""
    arrays, meta = store.load_champion(run_dir)
    try:
        batch = setup.representation.from_champion(arrays)
        obs_filter = ObsFilter.from_arrays(arrays, setup.info.obs_dim)
        return Champion(setup.representation.actor(batch), obs_filter, meta)
    except (KeyError, ValueError, TypeError, IndexError) as exc:  # arrays that are not its layout
        raise store.CorruptFile(f"{run_dir / rundir.CHAMPION_FILE}: {exc}") from exc
