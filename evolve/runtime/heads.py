"""Greedy actions of network outputs `z` (..., n_outputs): the heads of evolve's policies.

MLP heads: `binary` at threshold 0 (one unit, sigmoid(z) >= 0.5 picks the first action),
`categorical` (the arg-max), `squashed_box` (tanh scaled to the bounds, float32),
`clipped_box` (the outputs clipped to the bounds) and `raw_box` (the outputs themselves). NEAT
heads, on activated float64 outputs: `binary` at threshold 0.5, `categorical`, and `unit_box`
(clipped to [-1, 1], then scaled).
"""

import numpy as np


def binary(z: np.ndarray, start: int, threshold: float) -> np.ndarray:
    """Action `start` where the one output reaches `threshold`, `start + 1` elsewhere (int64)."""
    return np.subtract(start + 1, z[..., 0] >= threshold, dtype=np.int64)


def categorical(z: np.ndarray, start: int) -> np.ndarray:
    """`start` plus the index of the largest output (the first of equal ones), int64."""
    index = np.argmax(z, axis=-1).astype(np.int64, copy=False)
    return index + start if start else index


def squashed_box(z: np.ndarray, low: np.ndarray, span: np.ndarray) -> np.ndarray:
    """`low + (tanh(z) + 1) / 2 * span` in float32 (`low`, `span = high - low`: float32)."""
    if z.dtype != np.float32:
        squashed = (np.tanh(z) + np.float32(1.0)) * np.float32(0.5)
        return (low + squashed * span).astype(np.float32)
    out = np.tanh(z)
    out += np.float32(1.0)
    out *= np.float32(0.5)
    out *= span
    out += low
    return out


def clipped_box(z: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """`clip(z, low, high)` as float32 (ARS's linear policies act with their outputs)."""
    return np.clip(z, low, high).astype(np.float32, copy=False)


def raw_box(z: np.ndarray) -> np.ndarray:
    """`z` itself as float32, unclipped (the ARS reference code's actions: the env clamps them)."""
    return z.astype(np.float32, copy=False)


def unit_box(z: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """`clip(z, -1, 1)` scaled from [-1, 1] to [low, high] in float64, then float32."""
    unit = (np.clip(z, -1.0, 1.0) + 1.0) * 0.5
    return (low + unit * (high - low)).astype(np.float32)
