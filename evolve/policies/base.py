"""What a policy is to the rest of evolve.

An `Actor` is a stack of policies that acts in lockstep on observations `(P, E, obs_dim)`: P
individuals, E episodes each. A `Representation` says what an algorithm's candidate is (a row of
MLP parameters, a compiled NEAT genome): how candidates travel to workers in a `Batch`, how a
worker turns a batch into an actor, and how the champion is written to and read from its file.
A representation is built once per run and sent to every worker, so it must pickle.
"""

from collections.abc import Mapping
from typing import Any, Protocol, Self, TypeVar

import numpy as np


class Actor(Protocol):
    """A stack of policies acting on `(P, E, obs_dim)` observations."""

    n: int

    def act(self, obs: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray]:
        """Actions `(P, E, ...)` and a `(P, E)` mask of finite network outputs."""
        ...

    def subset(self, rows: np.ndarray) -> "Actor":
        """The actor restricted to some rows."""
        ...


class Batch(Protocol):
    """Candidates in transport form: a sequence that slices into batches of the same kind."""

    def __len__(self) -> int: ...

    def __getitem__(self, index: slice, /) -> Self: ...


B = TypeVar("B", bound=Batch)


class Representation(Protocol[B]):
    """What a candidate is, for the evaluator and the champion file."""

    def batch(self, candidates: Any) -> B:
        """`ask`'s candidates in the form chunks are cut from and sent in."""
        ...

    def concat(self, first: B, second: B) -> B:
        """Two batches as one, `first`'s candidates first."""
        ...

    def actor(
        self, batch: B, ids: np.ndarray | None = None, sample_key: int | None = None
    ) -> Actor:
        """The lockstep actor of a batch; `ids` (population indices) address sampling noise."""
        ...

    def champion_arrays(self, batch: B, index: int) -> dict[str, np.ndarray]:
        """Candidate `index` of a batch as the arrays of a champion file."""
        ...

    def from_champion(self, arrays: Mapping[str, np.ndarray]) -> B:
        """A batch of one from a champion file's arrays.

        `ValueError` naming the fault unless they are a candidate of this representation's
        layout, of finite values.
        """
        ...

    def describe(self, batch: B) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """Candidate 0 of a batch as a policy file's `network` and `head`, and their arrays.

        See `evolve.runtime.policyfile`, which runs them with numpy alone.
        """
        ...
