"""The MLP policy: a flat float32 (or float64) parameter vector <-> layers, a batched forward pass.

A population is a `(P, D)` array, one flat vector per individual. Each layer's weights are stored
row-major `(inputs, outputs)` followed by its biases, if it has them (`bias`: a layout without
them, as ARS's linear M x, plays zero biases, and a policy file holds them as zeros). A forward
pass takes observations shaped `(P, E, obs_dim)` (E episodes per individual) and runs one stacked
`numpy.matmul` per layer: each individual's `(E, inputs) @ (inputs, outputs)` product has the
same shape whatever the chunk it is evaluated in, which keeps results bit-identical across
worker counts (BLAS results can change with the shape of a product, never with the number of
products stacked).
"""

from dataclasses import dataclass

import numpy as np

from evolve.policies.heads import ActionHead
from evolve.runtime import mlp
from evolve.runtime.mlp import ACTIVATIONS, Layer

__all__ = ["ACTIVATIONS", "MLPActor", "MLPLayout"]


@dataclass(frozen=True)
class Piece:
    """Where one layer lies in the flat vector: its weights `[weights, biases)`, biases after."""

    inputs: int
    outputs: int
    weights: int  # offset of its (inputs x outputs) weights
    biases: int | None  # offset of its outputs biases; None without biases


@dataclass(frozen=True)
class MLPLayout:
    """Layer sizes `(obs_dim, hidden..., n_outputs)`, activation and action head of an MLP policy.

    `bias`: whether each layer has biases in the flat vector (without, it plays zero biases);
    `precision`: the dtype of its parameters, forward pass and input, "float32" or "float64".
    """

    sizes: tuple[int, ...]
    activation: str
    head: ActionHead
    bias: bool = True
    precision: str = "float32"

    @property
    def dtype(self) -> np.dtype:
        """Its parameters' dtype."""
        return np.dtype(self.precision)

    def pieces(self) -> list[Piece]:
        """Each layer's place in the flat vector, in order (the one order every user reads)."""
        pieces, offset = [], 0
        for i, o in zip(self.sizes[:-1], self.sizes[1:], strict=True):
            biases = offset + i * o if self.bias else None
            pieces.append(Piece(i, o, offset, biases))
            offset += i * o + (o if self.bias else 0)
        return pieces

    @property
    def n_params(self) -> int:
        """Length of the flat parameter vector."""
        return sum(p.inputs * p.outputs + (p.outputs if self.bias else 0) for p in self.pieces())

    def unflatten(self, params: np.ndarray) -> list[Layer]:
        """Split `(P, D)` flat vectors into contiguous `(P, in, out)` weights and `(P, 1, out)` biases."""
        params = np.asarray(params, dtype=self.dtype)
        if params.ndim != 2 or params.shape[1] != self.n_params:
            raise ValueError(f"expected parameters shaped (P, {self.n_params}), got {params.shape}")
        layers = []
        for p in self.pieces():
            w = params[:, p.weights : p.weights + p.inputs * p.outputs].reshape(
                -1, p.inputs, p.outputs
            )
            if p.biases is None:
                b = np.zeros((len(params), 1, p.outputs), dtype=self.dtype)
            else:
                b = params[:, p.biases : p.biases + p.outputs].reshape(-1, 1, p.outputs)
            layers.append((np.ascontiguousarray(w), np.ascontiguousarray(b)))
        return layers

    def outputs(self, layers: list[Layer], obs: np.ndarray) -> np.ndarray:
        """Network outputs `(P, E, n_outputs)` for observations `(P, E, obs_dim)`."""
        return mlp.outputs(layers, self.activation, obs)


class MLPActor:
    """A stack of MLP individuals acting in lockstep on `(P, E, obs_dim)` observations."""

    def __init__(
        self,
        layout: MLPLayout,
        params: np.ndarray,
        ids: np.ndarray | None = None,
        sample_key: int | None = None,
    ) -> None:
        """Build the stacked layers.

        Args:
            layout: the MLP's sizes, activation and head.
            params: `(P, D)` flat parameter vectors.
            ids: the individuals' indices in their population (they address the sampling noise).
            sample_key: set for stochastic actions, None for greedy ones.

        """
        self.layout = layout
        self._layers = layout.unflatten(params)
        self.n = self._layers[0][0].shape[0]
        self.ids = np.arange(self.n) if ids is None else np.asarray(ids)
        self.sample_key = sample_key
        # The layers with each bias repeated over the episodes, `(P, E, out)`: the forward pass
        # then adds contiguous arrays (the same sums as broadcasting `(P, 1, out)`, faster).
        self._wide: list[Layer] = []
        self._wide_episodes = -1

    @classmethod
    def _from_layers(
        cls, source: "MLPActor", layers: list[Layer], wide: list[Layer], ids: np.ndarray
    ) -> "MLPActor":
        actor = cls.__new__(cls)
        actor.layout, actor._layers, actor.ids = source.layout, layers, ids
        actor.n, actor.sample_key = len(ids), source.sample_key
        actor._wide, actor._wide_episodes = wide, source._wide_episodes if wide else -1
        return actor

    def _wide_layers(self, episodes: int) -> list[Layer]:
        if self._wide_episodes != episodes:
            self._wide = [
                (w, np.ascontiguousarray(np.broadcast_to(b, (self.n, episodes, b.shape[2]))))
                for w, b in self._layers
            ]
            self._wide_episodes = episodes
        return self._wide

    def act(self, obs: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray]:
        """Actions for every (individual, episode) and whether each output was finite.

        Returns:
            actions: `(P, E)` integers or `(P, E, k)` floats.
            finite: `(P, E)` booleans, False where the network produced NaN or inf.

        """
        z = self.layout.outputs(self._wide_layers(obs.shape[1]), obs)
        finite = np.isfinite(z[..., 0]) if z.shape[-1] == 1 else np.isfinite(z).all(axis=-1)
        head = self.layout.head
        if self.sample_key is None:
            return head.greedy(z), finite
        episodes = obs.shape[1]
        counters = (
            self.ids[:, None],
            np.arange(episodes)[None, :],
            np.full((1, 1), step, dtype=np.int64),
        )
        return head.sample(z, self.sample_key, counters), finite

    def subset(self, rows: np.ndarray) -> "MLPActor":
        """The actor restricted to the given rows (done only when an individual finishes)."""
        layers = [(w[rows], b[rows]) for w, b in self._layers]
        wide = []
        if self._wide:
            wide = [(w, b[rows]) for (w, _), (_, b) in zip(layers, self._wide, strict=True)]
        return MLPActor._from_layers(self, layers, wide, self.ids[rows])
