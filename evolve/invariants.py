"""Saved state read back through the invariants it keeps; `BadState` names the value at fault.

A checkpoint whose checksum holds can still hold values no run makes: a NaN theta, a negative
variance, a zero step size, a step count of -5. Restored, they make every candidate fail, or
change the search without a word. So every `restore` (and the readers of a checkpoint's
observation statistics and of a champion) reads its values through these functions: what each
state must be is stated where it is read, in one vocabulary, and a checkpoint that breaks it is
named in a warning and skipped like any other broken checkpoint.

>>> real_array("theta", [1.0, float("nan")], (2,))
Traceback (most recent call last):
...
evolve.invariants.BadState: theta holds nan at index 1: must be finite
>>> number("sigma", -0.5, above=0.0)
Traceback (most recent call last):
...
evolve.invariants.BadState: sigma = -0.5: must be a finite number > 0.0
"""

import math
from typing import Any

import numpy as np


class BadState(ValueError):
    """A saved value that breaks an invariant of the state it belongs to (the message names it)."""


def _bounds(low: float | None, above: float | None, high: float | None, below: float | None) -> str:
    parts = [
        f"{sign} {bound}"
        for sign, bound in ((">=", low), (">", above), ("<=", high), ("<", below))
        if bound is not None
    ]
    return " and ".join(parts)


def _outside(
    a: np.ndarray, low: float | None, above: float | None, high: float | None, below: float | None
) -> np.ndarray:
    """Where `a` breaks a bound (NaN breaks every one)."""
    out = np.zeros(a.shape, dtype=bool)
    if low is not None:
        out |= ~(a >= low)
    if above is not None:
        out |= ~(a > above)
    if high is not None:
        out |= ~(a <= high)
    if below is not None:
        out |= ~(a < below)
    return out


def _at(index: tuple[int, ...]) -> str:
    """Where in an array an element is, for a message ("" for a 0-d array)."""
    if not index:
        return ""
    return f" at index {index[0] if len(index) == 1 else index}"


def real_array(
    name: str,
    value: Any,
    shape: tuple[int, ...],
    *,
    low: float | None = None,
    above: float | None = None,
    finite: bool = True,
) -> np.ndarray:
    """`value` as a new float64 array of `shape`, each element finite and within the bounds.

    `finite=False` lets +-inf through (where the state means it), never NaN.
    """
    array = np.asarray(value)
    if array.dtype.kind not in "biuf":
        raise BadState(f"{name} holds {array.dtype} values, not real numbers")
    if array.shape != shape:
        raise BadState(f"{name} has shape {array.shape}, where {shape} is expected")
    array = array.astype(np.float64)
    checks = [
        (np.isnan(array) if not finite else ~np.isfinite(array), "must be finite"),
        (_outside(array, low, above, None, None), f"must be {_bounds(low, above, None, None)}"),
    ]
    for bad, rule in checks:
        if bad.any():
            index = tuple(int(i) for i in np.unravel_index(int(np.argmax(bad)), shape))
            raise BadState(f"{name} holds {array[index]}{_at(index)}: {rule}")
    return array


def number(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    above: float | None = None,
    high: float | None = None,
    below: float | None = None,
) -> float:
    """`value` as a float, if it is a finite real number (not a bool) within the bounds."""
    valid = type(value) in (int, float) and math.isfinite(value)
    if not valid or _outside(np.array(float(value)), low, above, high, below):
        bounds = _bounds(low, above, high, below)
        raise BadState(
            f"{name} = {value!r}: must be a finite number{' ' + bounds if bounds else ''}"
        )
    return float(value)


def integer(name: str, value: Any, *, low: int = 0, below: int | None = None) -> int:
    """`value`, if it is an int (not a bool) >= `low` (and < `below`)."""
    if type(value) is not int or value < low or (below is not None and value >= below):
        raise BadState(f"{name} = {value!r}: must be an integer {_bounds(low, None, None, below)}")
    return value


def count_array(name: str, value: Any) -> int:
    """A 0-d integer array (a saved count) as an int >= 0."""
    array = np.asarray(value)
    if array.shape != () or array.dtype.kind not in "iu":
        raise BadState(
            f"{name} is not one integer (an array of {array.dtype} shaped {array.shape})"
        )
    return integer(name, int(array))
