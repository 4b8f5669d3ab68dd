"""Candidates as flat float32 (or float64, `policy.precision`) parameter vectors of one MLP.

The GA, random search, the evolution strategies and REINFORCE optimise these.
A batch is a contiguous `(P, n_params)` array of that dtype; a worker turns it into an `MLPActor`, and the
champion file holds its row as `params`.
"""

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from evolve.policies import heads
from evolve.policies.heads import Description
from evolve.policies.mlp import MLPActor, MLPLayout

if TYPE_CHECKING:
    from evolve.config.sections import PolicySection
    from evolve.envs import EnvInfo


@dataclass(frozen=True)
class ParameterVectors:
    """The `Representation` of MLP parameter rows (see `evolve.policies.base`)."""

    layout: MLPLayout

    @classmethod
    def from_policy(cls, policy: "PolicySection", info: "EnvInfo") -> "ParameterVectors":
        """The MLP of `[policy]` between the env's observation and its action head."""
        head = heads.for_space(info.action_space, policy.action_std, policy.box_actions)
        sizes = (info.obs_dim, *policy.hidden, head.n_outputs)
        return cls(MLPLayout(sizes, policy.activation, head, policy.bias, policy.precision))

    @property
    def n_params(self) -> int:
        """Length of one candidate."""
        return self.layout.n_params

    @property
    def dtype(self) -> np.dtype:
        """Its candidates' dtype: float32, or float64 (`policy.precision`)."""
        return self.layout.dtype

    def batch(self, candidates: Any) -> np.ndarray:
        """Candidates as one contiguous `(P, n_params)` array of `dtype`."""
        rows = np.ascontiguousarray(candidates, dtype=self.dtype)
        if rows.ndim != 2 or rows.shape[1] != self.n_params:
            raise ValueError(f"expected candidates shaped (P, {self.n_params}), got {rows.shape}")
        return rows

    def concat(self, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        """The rows of both batches."""
        return np.concatenate([first, second])

    def actor(
        self, batch: np.ndarray, ids: np.ndarray | None = None, sample_key: int | None = None
    ) -> MLPActor:
        """The stacked MLPs of a batch."""
        return MLPActor(self.layout, batch, ids=ids, sample_key=sample_key)

    def champion_arrays(self, batch: np.ndarray, index: int) -> dict[str, np.ndarray]:
        """Row `index` as `params`."""
        return {"params": np.array(batch[index], dtype=self.dtype)}

    def from_champion(self, arrays: Mapping[str, np.ndarray]) -> np.ndarray:
        """The champion's `params` as a batch of one.

        `ValueError` unless they are `n_params` finite values of `dtype`.
        """
        params = arrays.get("params")
        if params is None or params.dtype != self.dtype or params.shape != (self.n_params,):
            raise ValueError(f"not a parameter vector of {self.n_params} {self.dtype} values")
        if not np.isfinite(params).all():
            raise ValueError(f"params holds {params[~np.isfinite(params)][0]}: must be finite")
        return params[None]

    def describe(self, batch: np.ndarray) -> Description:
        """Row 0 of a batch as a policy file's network and head (`evolve.runtime.policyfile`)."""
        layout = self.layout
        head, arrays = layout.head.describe()
        network = {"kind": "mlp", "sizes": list(layout.sizes), "activation": layout.activation}
        for k, (w, b) in enumerate(layout.unflatten(batch[:1])):
            arrays[f"weight_{k}"], arrays[f"bias_{k}"] = w[0], b[0, 0]
        return {"network": network, "head": head}, arrays
