"""A run's saved champion, ready to act.

Its actor, the observation filter it was evolved with, and its record (generation, training
fitness, latest held-out return). The same check (`playable`) reads the champion of a champion
file and of a checkpoint: a candidate of the run's layout, of finite values, with an observation
filter exactly when the run normalises observations.
"""

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from evolve import invariants
from evolve.core import rundir, store
from evolve.policies.base import Actor, Representation
from evolve.policies.normalization import ObsFilter

if TYPE_CHECKING:
    from evolve.evaluation import Setup


@dataclass
class Champion:
    """The champion of a run.

    Attributes:
        actor: a greedy actor of one individual.
        obs_filter: what it sees of an observation (None: the observation itself).
        meta: its record: `generation`, `fitness`, `eval_return`, `env`, `algorithm`.
        representation: the run's, of which `batch` holds the champion alone.
        batch: the champion as a batch of one.
    """

    actor: Actor
    obs_filter: ObsFilter | None
    meta: dict[str, Any]
    representation: Representation[Any]
    batch: Any

    def act(self, obs: np.ndarray, step: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Greedy actions `(n, ...)` for raw observations `(n, obs_dim)`, and which are finite.

        The observations are filtered as they come (float64 for a float64 space, as in training)
        and only then cast to the policy's float32.
        """
        raw = np.asarray(obs)[None]
        seen = raw.astype(np.float32) if self.obs_filter is None else self.obs_filter(raw)
        actions, finite = self.actor.act(seen, step)
        return actions[0], finite[0]


def playable(
    arrays: dict[str, np.ndarray], representation: Representation[Any], filter_dim: int | None
) -> tuple[Any, ObsFilter | None]:
    """A champion's batch of one and the filter it plays with; `ValueError` naming the fault.

    Its arrays are exactly those of the representation's champion (and of a filter): no other.

    Args:
        arrays: the champion's arrays, as `Representation.champion_arrays` and
            `ObsFilter.to_arrays` wrote them.
        representation: the run's (`from_champion` checks the layout and the values).
        filter_dim: the observation length of a normalising run, whose champion holds a filter of
            that many values; None for a run that does not normalise, whose champion holds none.
    """
    batch = representation.from_champion(arrays)
    known = {*representation.champion_arrays(batch, 0), *ObsFilter.KEYS}
    unknown = sorted(set(arrays) - known)
    if unknown:
        raise invariants.BadState(f"an array {unknown[0]} that no champion has")
    if filter_dim is not None:
        if not any(key in arrays for key in ObsFilter.KEYS):
            raise invariants.BadState(
                f"no observation filter ({', '.join(ObsFilter.KEYS)}), but the run normalises "
                "observations"
            )
        return batch, ObsFilter.from_arrays(arrays, filter_dim)
    if any(key in arrays for key in ObsFilter.KEYS):
        raise invariants.BadState(
            "an observation filter, but the run does not normalise observations"
        )
    return batch, None


def load(run_dir: Path, setup: "Setup", normalizes: bool) -> Champion:
    """The saved champion of a run; `UsageError` naming the file if there is none or it is bad.

    `normalizes`: whether the run normalises observations (`policy.normalize_obs`).
    """
    arrays, meta = store.load_champion(run_dir)
    filter_dim = setup.info.obs_dim if normalizes else None
    try:
        batch, obs_filter = playable(arrays, setup.representation, filter_dim)
        actor = setup.representation.actor(batch)
        return Champion(actor, obs_filter, meta, setup.representation, batch)
    except (KeyError, ValueError, TypeError, IndexError) as exc:  # arrays that are not its layout
        raise store.CorruptFile(f"{run_dir / rundir.CHAMPION_FILE}: {exc}") from exc
