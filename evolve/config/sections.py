"""The common config sections (`[run]`, `[env]`, `[policy]`, `[evaluation]`), and checking a value.

Each section is a frozen dataclass of `fields.setting` fields; an algorithm's section is its
`Settings` class (see `evolve.core.algorithm`), known through `plugins`. A section's `check()`
returns cross-field problems as `(key, message)` pairs.
"""

import dataclasses
import typing
from dataclasses import dataclass
from typing import Any

from evolve.config.fields import coerce, setting
from evolve.config.plugins import algorithms

#: Which candidates of a generation play the same episode starts (`evaluation.starts`): all of
#: them (common random numbers), each mirrored pair, or each candidate on its own.
STARTS = ("shared", "pairs", "own")


def playable_starts(algorithm: Any) -> tuple[str, ...]:
    """The `evaluation.starts` values an algorithm (class) can play: "pairs" needs mirrored pairs."""
    return tuple(s for s in STARTS if s != "pairs" or algorithm.mirrored_pairs)


@dataclass(frozen=True)
class RunSection:
    """The `[run]` section: what to run and when to stop."""

    algorithm: str = setting("ga", doc="the algorithm (a name of the registry)")
    seed: int = setting(0, low=0, doc="run seed; the same seed gives the same run")
    generations: int = setting(100, low=1, doc="generations to run at most")
    target: float | None = setting(
        None,
        allow_inf=True,
        doc="stop once the held-out return reaches this (default: env threshold)",
    )
    max_env_steps: int = setting(
        0, low=0, doc="stop after this many training env steps (0: no limit)"
    )
    eval_every: int = setting(10, low=0, doc="held-out evaluation every N generations (0: never)")
    eval_every_steps: int = setting(
        0, low=0, doc="also a held-out evaluation every N training env steps (0: never)"
    )
    eval_episodes: int = setting(100, low=1, doc="episodes of a held-out evaluation")
    eval_block: int = setting(
        0, low=0, doc="held-out episodes per block, blocks shared by the workers (0: one block)"
    )
    champion: str = setting(
        "best",
        choices=("best", "latest"),
        doc="the champion: the best contender by training fitness so far, or the latest "
        "generation's (a policy gradient's is always its latest)",
    )
    checkpoint_every: int = setting(5, low=1, doc="write a checkpoint every N generations")
    keep_checkpoints: int = setting(3, low=1, doc="how many of the newest checkpoints to keep")

    def check(self) -> list[tuple[str, str]]:
        """The algorithm must be registered; held-out blocks must divide the held-out episodes."""
        known = algorithms()
        if self.algorithm not in known:
            return [("algorithm", f"unknown algorithm (known: {', '.join(known)})")]
        if self.eval_block and self.eval_episodes % self.eval_block:
            return [("eval_block", f"must divide eval_episodes ({self.eval_episodes})")]
        return []


@dataclass(frozen=True)
class EnvSection:
    """The `[env]` section."""

    id: str = setting("CartPole-v1", doc="Gymnasium env id, or module:Id")
    max_episode_steps: int = setting(0, low=0, doc="episode step limit (0: the env's own)")
    kwargs: dict[str, Any] = setting({}, doc="keyword arguments for gymnasium.make")


@dataclass(frozen=True)
class PolicySection:
    """The `[policy]` section: the MLP, its actions and what it sees."""

    hidden: tuple[int, ...] = setting([16], low=1, doc="hidden layer sizes ([]: a linear policy)")
    activation: str = setting("tanh", choices=("tanh", "elu", "relu"), doc="hidden activation")
    bias: bool = setting(True, doc="each layer adds a bias (false: weights only, as ARS's M x)")
    precision: str = setting(
        "float32",
        choices=("float32", "float64"),
        doc="dtype of the MLP's parameters and forward pass (ARS's code: float64); "
        "observations reach it as float32",
    )
    stochastic: bool = setting(False, doc="sample actions instead of taking the most likely")
    action_std: float = setting(0.1, low=0.0, doc="std of the noise of sampled Box actions")
    box_actions: str = setting(
        "tanh",
        choices=("tanh", "clip", "raw"),
        doc="Box actions: tanh of the outputs scaled to the bounds, the outputs clipped to them, "
        "or the outputs unclipped (the env clamps them, as MuJoCo does)",
    )
    normalize_obs: bool = setting(
        False, doc="standardise observations with running statistics of training rollouts"
    )
    obs_clip: float = setting(
        0.0,
        low=0.0,
        doc="clip standardised observations to +-this (0: no clipping); needs normalize_obs",
    )

    def check(self) -> list[tuple[str, str]]:
        """Cross-field problems as (key, message): a clip without normalisation does nothing."""
        if self.obs_clip and not self.normalize_obs:
            return [("obs_clip", "clips standardised observations: set normalize_obs = true too")]
        return []


@dataclass(frozen=True)
class EvaluationSection:
    """The `[evaluation]` section: fitness and where it is computed."""

    episodes: int = setting(5, low=1, doc="episodes per fitness evaluation")
    starts: str = setting(
        "shared",
        choices=STARTS,
        before="shared",
        doc="which candidates share episode starts: all, each mirrored pair, or none "
        "(default: the algorithm's)",
    )
    count_center: bool = setting(
        True,
        doc="count the centre's training episodes in env_steps and evaluations "
        "(false: uncounted, as held-out episodes are)",
    )
    reward_shift: float = setting(
        0.0, doc="subtracted from each reward the algorithm learns from (history: the env's own)"
    )
    reward_floor: float | None = setting(
        None,
        doc="each reward the algorithm learns from is raised to at least this (none: unchanged;"
        " history and held-out: the env's own)",
    )
    backend: str = setting(
        "process", choices=("serial", "process", "ray"), doc="where episodes run"
    )
    ray_address: str = setting(
        "", doc="with backend ray: HOST:PORT of a cluster to join ('': a private local Ray)"
    )
    workers: int = setting(0, low=0, doc="worker processes (0: one per core)")
    chunks_per_worker: int = setting(
        0, low=0, doc="chunks per worker and generation (0: 1 on evolve's own dynamics, else 4)"
    )
    vector_env: bool = setting(
        True,
        doc="step classic-control envs with evolve's own lockstep dynamics (false: a loop of envs)",
    )
    chunk_timeout: float = setting(
        0.0, low=0.0, doc="seconds before a chunk's worker counts as hung (0: from episode length)"
    )
    retries: int = setting(2, low=0, doc="times a chunk whose worker died or hung is retried")


COMMON: dict[str, type[Any]] = {
    "run": RunSection,
    "env": EnvSection,
    "policy": PolicySection,
    "evaluation": EvaluationSection,
}


def check_value(section_cls: type[Any], section: str, key: str, value: Any) -> Any:
    """`value` converted to the type of `section.key`; `ValueError(message)` if it is not valid."""
    fields = {f.name: f for f in dataclasses.fields(section_cls)}
    if key not in fields:
        raise ValueError(f"unknown key (known: {', '.join(fields)})")
    kind = typing.get_type_hints(section_cls)[key]
    converted, message = coerce(value, kind, dict(fields[key].metadata))
    if message:
        raise ValueError(message)
    return converted


def show(value: Any) -> str:
    """A value as an error message quotes it: its repr, cut at 60 characters."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
