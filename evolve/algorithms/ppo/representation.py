"""PPO's candidate for a Box action space: the actor's MLP parameters and its learned log std.

A row is `(D + k,)` float32: the MLP's parameters in `MLPLayout.unflatten`'s order, then the
state-independent log std of the Gaussian its sampled actions draw (k action dimensions). The
workers sample with std = exp(log std) of the row; greedy play, the champion's policy file and
its ONNX export use the MLP alone, as any MLP policy's. For a Discrete space PPO's candidate is
the plain MLP row (`ParameterVectors`).
"""

from dataclasses import dataclass, replace

import numpy as np

from evolve.policies.heads import BoxHead, Description
from evolve.policies.mlp import MLPActor
from evolve.policies.vectors import ParameterVectors


@dataclass(frozen=True)
class GaussianVectors(ParameterVectors):
    """MLP rows with a learned log std per action dimension (a `Representation`)."""

    @property
    def n_log_std(self) -> int:
        """k: one log std per action dimension."""
        return self.layout.head.n_outputs

    @property
    def n_params(self) -> int:
        """Length of one candidate: the MLP's parameters and the log std."""
        return self.layout.n_params + self.n_log_std

    def actor(
        self, batch: np.ndarray, ids: np.ndarray | None = None, sample_key: int | None = None
    ) -> MLPActor:
        """The stacked MLPs, sampling with the batch's std (all its rows share one log std)."""
        head = self.layout.head
        if not isinstance(head, BoxHead):
            raise TypeError("a learned log std is for a Box head")
        log_std = batch[:, self.layout.n_params :]
        if len(batch) and not (log_std == log_std[0]).all():
            raise ValueError("the rows of a batch of PPO policies share one log std")
        std = np.exp(log_std[0]) if len(batch) else np.ones(self.n_log_std, dtype=np.float32)
        layout = replace(self.layout, head=BoxHead(head.low, head.high, std, head.actions))
        return MLPActor(layout, batch[:, : self.layout.n_params], ids=ids, sample_key=sample_key)

    def describe(self, batch: np.ndarray) -> Description:
        """Row 0's MLP as a policy file's network and head (greedy play needs no std)."""
        return ParameterVectors(self.layout).describe(batch[:, : self.layout.n_params])
