"""What every worker of a run builds once: its envs and the algorithm's representation."""

from dataclasses import dataclass
from typing import Any

from evolve.envs import EnvInfo
from evolve.policies.base import Representation


@dataclass(frozen=True)
class Setup:
    """Sent to each worker once, at pool start (it must pickle).

    Attributes:
        info: the env.
        max_episode_steps: the episode step limit.
        vector_env: step the env's numpy vector version where it has one.
        representation: what a candidate is and how it becomes an actor.
    """

    info: EnvInfo
    max_episode_steps: int
    vector_env: bool
    representation: Representation[Any]
