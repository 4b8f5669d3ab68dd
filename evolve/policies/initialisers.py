"""The initial weights of an MLP as the gradient and ES reference codes draw them, as one flat vector.

Each walks `MLPLayout.pieces()`, the flat vector's own order, so a layout without biases gets none;
biases start at zero in all three. They differ in the weights, each as its reference draws them:
PPO's orthogonal matrices (Stable-Baselines3), REINFORCE's Glorot-uniform (Keras' Dense default)
and OpenAI-ES's normalised columns (its starter code's `normc_initializer`).
"""

import math
from collections.abc import Callable

import numpy as np

from evolve.policies.mlp import MLPLayout, Piece


def _zero_biases(layout: MLPLayout, weights: Callable[[Piece, bool], np.ndarray]) -> np.ndarray:
    """The flat vector of each layer's `weights(piece, is_last)`, then its zero biases if any."""
    parts = []
    pieces = layout.pieces()
    for k, p in enumerate(pieces):
        parts.append(np.ravel(weights(p, k == len(pieces) - 1)))
        if p.biases is not None:
            parts.append(np.zeros(p.outputs))
    return np.concatenate(parts)


def orthogonal(layout: MLPLayout, output_gain: float, rng: np.random.Generator) -> np.ndarray:
    """Orthogonal weights (gain sqrt(2) on hidden layers, `output_gain` on the last), zero biases.

    Stable-Baselines3's initialisation: 0.01 for the policy's output, 1 for the value's.
    """

    def weights(p: Piece, last: bool) -> np.ndarray:
        a = rng.standard_normal((max(p.inputs, p.outputs), min(p.inputs, p.outputs)))
        q, r = np.linalg.qr(a)
        q = q * np.sign(np.diag(r))
        return (output_gain if last else math.sqrt(2.0)) * (q if p.inputs >= p.outputs else q.T)

    return _zero_biases(layout, weights)


def glorot_uniform(layout: MLPLayout, rng: np.random.Generator) -> np.ndarray:
    """Keras' default Dense initialisation: U(+-sqrt(6 / (fan_in + fan_out))) weights, zero biases."""

    def weights(p: Piece, last: bool) -> np.ndarray:
        limit = np.sqrt(6.0 / (p.inputs + p.outputs))
        return rng.uniform(-limit, limit, p.inputs * p.outputs)

    return _zero_biases(layout, weights)


def normalised_columns(
    layout: MLPLayout, output_norm: float, rng: np.random.Generator
) -> np.ndarray:
    """Each unit's incoming weights a Gaussian of norm 1 (`output_norm` on the last), zero biases.

    openai/evolution-strategies-starter's policies (`normc_initializer(1.0)` on hidden layers,
    `(0.01)` on the action layer, `tf_util.dense`'s zero biases): small equal outputs whose
    differences still follow the observation, so a first generation's perturbations already
    change the actions, where N(0, 0.1) biases can hold one action in every state.
    """

    def weights(p: Piece, last: bool) -> np.ndarray:
        w = rng.standard_normal((p.inputs, p.outputs))
        return w * (
            (output_norm if last else 1.0) / np.sqrt(np.square(w).sum(axis=0, keepdims=True))
        )

    return _zero_biases(layout, weights)
