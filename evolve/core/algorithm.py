"""The algorithm interface: `ask` for candidates, `tell` their fitness.

Bookkeeping (generation counter, champion, step totals, history, checkpoints, reporting) lives in
the session (`evolve.core.session`), once for every algorithm; an algorithm proposes and learns.
What a candidate is (parameter rows, NEAT genomes) is the algorithm's `Representation`, which the
workers use to turn candidates into actors and the session to save the champion.

A new algorithm subclasses `Algorithm`, sets `name` and `Settings` (a frozen dataclass of
`evolve.config.fields.setting` fields: its config section), writes `ask`, `tell` and, if it keeps
more than its generator, `state`/`restore`; then `evolve.register(cls)`, and
`evolve.check_algorithm(cls)` tells whether it keeps the contract. What it needs of its
evaluations beyond fitness is one value (`Needs`), and what it records beside the session's
history one channel (`Records`, filled by `record`).
"""

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Generic, TypeVar

import numpy as np

from evolve.policies.vectors import ParameterVectors

if TYPE_CHECKING:
    from evolve.config import Config, Sources
    from evolve.config.sections import PolicySection
    from evolve.envs import EnvInfo
    from evolve.evaluation import Evaluation
    from evolve.policies.base import Representation

Record = Sequence[object]


@dataclass(frozen=True)
class Needs:
    """What an algorithm needs of its training evaluations, and how the session reads them.

    The defaults suit a population method, which learns from fitness alone. A policy-gradient
    method (REINFORCE, PPO) learns from the episodes of its one current policy:
    `POLICY_GRADIENT`.

    Attributes:
        sampled_actions: every training episode samples its actions (the exploration a policy
            gradient learns from); otherwise they follow `policy.stochastic`.
        trajectories: `tell` gets the episodes themselves (observations, actions, rewards).
        current_policy: the one candidate is the current policy, whose sampled returns are not
            comparable over time: the champion is the latest, not the best so far, and the
            history summarises the episodes' returns, not the candidates' fitness.
    """

    sampled_actions: bool = False
    trajectories: bool = False
    current_policy: bool = False


POLICY_GRADIENT = Needs(sampled_actions=True, trajectories=True, current_policy=True)


@dataclass(frozen=True)
class Records:
    """What an algorithm records beside the session's history, declared once (NEAT: its species).

    Attributes:
        columns: extra `history.csv` columns.
        files: extra CSV files of the run directory, name -> header; each generation appends its
            rows (the first column is the generation), cut back on resume like the history.
    """

    columns: tuple[str, ...] = ()
    files: Mapping[str, tuple[str, ...]] = field(default_factory=dict)


@dataclass(frozen=True)
class Recorded:
    """One generation's extra records, as `Algorithm.record` gives them.

    Attributes:
        values: of `Records.columns`, for the generation's history row.
        rows: for each of `Records.files`, the rows it appends.
        champion_files: name -> text of files describing the candidate that became champion.
    """

    values: Mapping[str, Any] = field(default_factory=dict)
    rows: Mapping[str, Sequence[Record]] = field(default_factory=dict)
    champion_files: Mapping[str, str] = field(default_factory=dict)


S = TypeVar("S")  # the algorithm's settings: its config section's dataclass
#: Bytes a candidate's parameter takes, roughly: float64 in the population and its offspring, and
#: float32 in the batch the workers are sent.
BYTES_PER_PARAMETER = 8 + 8 + 4


class Algorithm(ABC, Generic[S]):
    """An optimiser of policies that proposes candidates and learns from their fitness."""

    name: ClassVar[str]
    Settings: ClassVar[type[Any]]
    #: Defaults this algorithm brings to other sections, below presets, files and flags.
    config_defaults: ClassVar[Mapping[str, Mapping[str, Any]]] = {}
    #: Which of a generation's candidates share episode starts unless `evaluation.starts` says
    #: otherwise: "shared" (all of them: common random numbers), "pairs" (each mirrored pair),
    #: "own" (each candidate its own). The default of the config's key, below every source.
    starts: ClassVar[str] = "shared"
    #: Whether its candidates come in mirrored pairs, which `evaluation.starts = "pairs"` needs
    #: (`start_groups` then says which candidates form a pair).
    mirrored_pairs: ClassVar[bool] = False
    #: What its training evaluations must give it, and how the session reads them.
    needs: ClassVar[Needs] = Needs()
    #: What it records beside the session's history (filled each generation by `record`).
    records: ClassVar[Records] = Records()
    #: Whether the arrays of `state()` keep the shapes a fresh instance's have (a resume refuses
    #: a checkpoint whose arrays do not); False for a state that grows, as NEAT's genomes do.
    fixed_state_shapes: ClassVar[bool] = True

    def __init__(
        self, settings: S, representation: "Representation[Any]", rng: np.random.Generator
    ) -> None:
        self.settings = settings
        self.representation = representation
        self.rng = rng

    @classmethod
    def representation_for(
        cls, settings: S, policy: "PolicySection", info: "EnvInfo"
    ) -> "Representation[Any]":
        """What its candidates are, for its resolved settings (default: the `[policy]` MLP's rows)."""
        return ParameterVectors.from_policy(policy, info)

    @classmethod
    def population_size(cls, settings: Any, n_params: int) -> int:
        """How many candidates a generation asks (default: `settings.pop_size`, 1 without one)."""
        return int(getattr(settings, "pop_size", 1))

    @classmethod
    def memory_bytes(cls, settings: Any, n_params: int) -> int:
        """Roughly the memory its state and a generation's candidates (and center) take.

        Checked, with what their rollouts take, against the machine's available memory before a
        run makes its directory (`evolve.core.memory`).
        """
        return BYTES_PER_PARAMETER * (cls.population_size(settings, n_params) + 1) * n_params

    @classmethod
    def resolve_config(
        cls, settings: S, config: "Config", info: "EnvInfo", sources: "Sources | None"
    ) -> S:
        """Its settings resolved against the env and the rest of the config (default: unchanged).

        For what depends on the env's spaces or on other, already resolved sections (the run's
        budget, the steps a generation plays). `sources` says where each value came from, for
        a `UsageError` naming the key; the config validates the values returned as it does any
        other.
        """
        return settings

    @classmethod
    def start_groups(cls, starts: str, asked: int) -> np.ndarray:
        """The start group of each of `asked` candidates, `(asked,)` ints from 0 up.

        Candidates of one group play the same episode starts (`evolve.core.starts`): one group
        for all under "shared", one per candidate under "own"; an algorithm with
        `mirrored_pairs` says which candidates form each pair, for "pairs".
        """
        if starts == "shared":
            return np.zeros(asked, dtype=np.int64)
        if starts == "own":
            return np.arange(asked, dtype=np.int64)
        raise ValueError(f"{cls.__name__} has no mirrored pairs for starts = {starts!r}")

    @abstractmethod
    def ask(self) -> Any:
        """The candidates to evaluate, in any form its representation's `batch` accepts."""

    @abstractmethod
    def tell(self, fitness: np.ndarray, evaluation: "Evaluation | None" = None) -> None:
        """Learn from the candidates' fitness `(P,)` (NaN marks a failed candidate).

        `evaluation` is the whole evaluation of `ask`'s candidates (per-episode returns and
        lengths, and the recorded episodes when `needs.trajectories` is set); the session always
        passes it, and an algorithm that learns from fitness alone may be told without it.
        """

    def center(self) -> Any | None:
        """The one candidate this algorithm stands behind, or None.

        A distribution-based method returns its mean: the session evaluates it beside `ask`'s
        candidates (its env steps counted; on their episodes, or on its own start: see
        `evolve.core.starts`), and only it can become the champion. None (the default): the
        champion is the best of the asked candidates.
        """
        return None

    def record(self, champion: int | None) -> Recorded:
        """The extra records of the generation just told (`records`), if it declares any.

        `champion` is the asked candidate that has just become the champion, if one has: its
        `champion_files` describe it.
        """
        return Recorded()

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Everything the next `ask` depends on: arrays, and JSON-able metadata (the RNG state)."""
        return {}, {"rng": self.rng.bit_generator.state}

    def restore(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Return to a saved `state()`.

        A checkpoint's checksum says only that the file is as written: `restore` is where an
        algorithm states what its state must be, reading each value through `evolve.invariants`
        (finite, positive, an integer...), so that a value no run makes raises `BadState` naming
        it, and the resume falls back to an older checkpoint instead of running on it.
        """
        self.rng.bit_generator.state = meta["rng"]
