"""NEAT's candidates for the evaluator: compiled genomes, packed into `GenomeBatch`es."""

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from evolve.algorithms.neat.genome import CompiledGenome, GenomeBatch
from evolve.algorithms.neat.network import NEATActor, NEATNetworks
from evolve.policies.heads import ActionHead, Description
from evolve.runtime.neat import ACTIVATION_NAMES, AGGREGATION_NAMES


@dataclass(frozen=True)
class CompiledGenomes:
    """The `Representation` of compiled NEAT genomes (see `evolve.policies.base`).

    Attributes:
        n_inputs: network inputs (the observation's length).
        head: reads the networks' outputs as actions (`evolve.algorithms.neat.heads`).
    """

    n_inputs: int
    head: ActionHead

    @property
    def n_outputs(self) -> int:
        """Network outputs."""
        return self.head.n_outputs

    def batch(self, candidates: Any) -> GenomeBatch:
        """Genomes packed into one `GenomeBatch`: a dozen arrays to send, not a dozen per genome."""
        return candidates if isinstance(candidates, GenomeBatch) else GenomeBatch.pack(candidates)

    def concat(self, first: GenomeBatch, second: GenomeBatch) -> GenomeBatch:
        """The genomes of both batches."""
        return GenomeBatch.pack([*first, *second])

    def actor(
        self, batch: GenomeBatch, ids: np.ndarray | None = None, sample_key: int | None = None
    ) -> NEATActor:
        """The stacked networks of a batch."""
        return NEATActor(NEATNetworks(batch), self.head, ids, sample_key)

    def champion_arrays(self, batch: GenomeBatch, index: int) -> dict[str, np.ndarray]:
        """Genome `index` as arrays (`CompiledGenome.to_arrays`)."""
        return dict(batch[index].to_arrays())

    def from_champion(self, arrays: Mapping[str, np.ndarray]) -> GenomeBatch:
        """The champion genome as a batch of one; `ValueError` if it does not fit."""
        genome = CompiledGenome.from_arrays(arrays)
        if genome.n_outputs != self.n_outputs or genome.n_inputs != self.n_inputs:
            raise ValueError(
                f"a network of {genome.n_inputs} inputs and {genome.n_outputs} outputs, not "
                f"{self.n_inputs} and {self.n_outputs}"
            )
        return GenomeBatch.pack([genome])

    def describe(self, batch: GenomeBatch) -> Description:
        """Genome 0 of a batch as a policy file's network and head (`evolve.runtime.policyfile`)."""
        head, arrays = self.head.describe()
        genome = dict(batch[0].to_arrays())
        network = {
            "kind": "neat",
            "n_inputs": int(genome.pop("n_inputs")),
            "activations": list(ACTIVATION_NAMES),
            "aggregations": list(AGGREGATION_NAMES),
        }
        return {"network": network, "head": head}, {**arrays, **genome}
