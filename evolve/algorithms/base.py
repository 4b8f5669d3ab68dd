"""The algorithm interface: `ask` for candidates, `tell` their fitness.

Bookkeeping (generation counter, champion, step totals, history, checkpoints, reporting) lives in
the session (`evolve.core.session`), once for every algorithm; an algorithm proposes and learns.
What a candidate is (parameter rows, NEAT genomes) is the algorithm's `Representation`, which the
workers use to turn candidates into actors and the session to save the champion.

A new algorithm subclasses `Algorithm`, sets `name` and `Settings` (a frozen dataclass of
`evolve.config.fields.setting` fields: its config section), writes `ask`, `tell` and, if it keeps
more than its generator, `state`/`restore`; then `evolve.register(cls)`, and
`evolve.check_algorithm(cls)` tells whether it keeps the contract.
"""

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, ClassVar, Generic, TypeVar

import numpy as np

if TYPE_CHECKING:
    from evolve.config import Config, Sources
    from evolve.envs import EnvInfo
    from evolve.evaluation import Evaluation
    from evolve.policies.base import Representation

Record = Sequence[object]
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
    #: Extra `history.csv` columns, filled by `history_values`.
    history_columns: ClassVar[tuple[str, ...]] = ()
    #: Extra CSV files of the run directory, name -> header, appended from `records` each
    #: generation (the first column is the generation) and cut back on resume like the history.
    record_files: ClassVar[Mapping[str, tuple[str, ...]]] = {}
    #: Whether its evaluations always sample actions (policy gradients need the exploration);
    #: otherwise they follow `policy.stochastic`.
    samples_actions: ClassVar[bool] = False
    #: Whether `tell` needs the episodes themselves (observations, actions, rewards).
    records_episodes: ClassVar[bool] = False
    #: True: the champion is the best contender so far; False: the latest one (the current policy
    #: of a gradient method, whose training returns are sampled and not comparable over time).
    keeps_best_champion: ClassVar[bool] = True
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
    def representation_for(cls, cfg: "Config", info: "EnvInfo") -> "Representation":
        """What this algorithm's candidates are, for a resolved config (default: MLP parameters)."""
        from evolve.policies.vectors import ParameterVectors

        return ParameterVectors.from_config(cfg, info)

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
    def resolve_config(cls, cfg: "Config", info: "EnvInfo", sources: "Sources | None") -> "Config":
        """The config with this algorithm's env-dependent values resolved (default: unchanged)."""
        return cfg

    @abstractmethod
    def ask(self) -> Any:
        """The candidates to evaluate, in any form its representation's `batch` accepts."""

    @abstractmethod
    def tell(self, fitness: np.ndarray, evaluation: "Evaluation | None" = None) -> None:
        """Learn from the candidates' fitness `(P,)` (NaN marks a failed candidate).

        `evaluation` is the whole evaluation of `ask`'s candidates (per-episode returns and
        lengths, and the recorded episodes when `records_episodes` is set); the session always
        passes it, and an algorithm that learns from fitness alone may be told without it.
        """

    def center(self) -> Any | None:
        """The one candidate this algorithm stands behind, or None.

        A distribution-based method returns its mean: the session evaluates it beside `ask`'s
        candidates, on the same episodes (its env steps counted), and only it can become the
        champion. None (the default): the champion is the best of the asked candidates.
        """
        return None

    def summary_values(self, evaluation: "Evaluation") -> np.ndarray:
        """The values the history's best/mean/median/std/min summarise (default: the fitness)."""
        return evaluation.fitness

    def history_values(self) -> dict[str, Any]:
        """Values of `history_columns` for the generation just evaluated."""
        return {}

    def records(self) -> dict[str, list[Record]]:
        """Rows for each of `record_files`, for the generation just evaluated."""
        return {}

    def champion_extras(self, index: int) -> dict[str, str]:
        """Extra files (name -> text) describing asked candidate `index` as it becomes champion."""
        return {}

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


def ranking(fitness: np.ndarray) -> np.ndarray:
    """Indices from best to worst; failed (NaN) candidates last, ties broken by index.

    >>> ranking(np.array([1.0, np.nan, 3.0, 1.0])).tolist()
    [2, 0, 3, 1]
    """
    key = np.where(np.isnan(fitness), -np.inf, fitness)
    return np.argsort(-key, kind="stable")
