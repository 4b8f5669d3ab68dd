"""The MLP forward pass: one stacked `numpy.matmul` per layer, the activation between layers.

Weights are `(P, inputs, outputs)` and biases `(P, 1 or E, outputs)`, float32 (or float64: the
forward pass computes in the weights' dtype), for observations `(P, E, inputs)`: each
individual's `(E, inputs) @ (inputs, outputs)` product has the same shape whatever else is
stacked with it (see `evolve.policies.mlp`).
"""

from collections.abc import Callable

import numpy as np


def _elu(x: np.ndarray) -> np.ndarray:
    return np.where(x > 0, x, np.expm1(np.minimum(x, 0)))


def _relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, 0)


ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "tanh": np.tanh,
    "elu": _elu,
    "relu": _relu,
}

# The activations that are one ufunc, applied in place in the forward pass (same values).
_IN_PLACE: dict[str, np.ufunc] = {"tanh": np.tanh}

Layer = tuple[np.ndarray, np.ndarray]


def outputs(layers: list[Layer], activation: str, obs: np.ndarray) -> np.ndarray:
    """Network outputs `(P, E, n_outputs)` for observations `(P, E, obs_dim)`."""
    act = _IN_PLACE.get(activation)
    h = np.ascontiguousarray(obs, dtype=layers[0][0].dtype)
    last = len(layers) - 1
    for k, (w, b) in enumerate(layers):
        h = np.matmul(h, w)
        h += b
        if k < last:
            if act is None:
                h = ACTIVATIONS[activation](h)
            else:
                act(h, out=h)
    return h
