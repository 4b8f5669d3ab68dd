"""What a sub-env returns, checked as it is stacked: observations and rewards evolve can use.

An observation must have its observation space's shape and a real (bool, integer or float)
dtype; a reward must be one real number. Anything else is a bug in the env, reported as
`EnvValueError` (exit 1, one line naming the env and the value) instead of failing later,
somewhere in numpy, as an unexpected error. NaN and inf are the rollout's to find.
"""

import reprlib
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from evolve.errors import EnvValueError

REAL = "biuf"  # numpy dtype kinds that convert to floats exactly as the rollout needs


def _stacked(values: Sequence[Any]) -> np.ndarray | None:
    try:
        return np.asarray(values)
    except (ValueError, TypeError):  # ragged shapes, objects numpy cannot stack
        return None


def _real_array(value: Any) -> np.ndarray | None:
    try:
        array = np.asarray(value)
    except (ValueError, TypeError):
        return None
    return array if array.dtype.kind in REAL else None


def _wrong_observation(obs: Sequence[Any], space: gym.spaces.Space[Any]) -> str:
    for one in obs:
        array = _real_array(one)
        if array is None:
            return f"{reprlib.repr(one)} ({type(one).__name__}), not an array of numbers"
        if array.shape != space.shape:
            return f"shaped {array.shape}"
    return "that do not stack"


def observation_dtype(space: gym.spaces.Space[Any]) -> np.dtype:
    """The float dtype that holds every value of a space's dtype.

    float32, or float64 for a float64 space (or 32- or 64-bit integers), whose values float32
    would round or overflow.
    """
    return np.promote_types(space.dtype or np.float32, np.float32)


def observations(env_id: str, space: gym.spaces.Space[Any], obs: Sequence[Any]) -> np.ndarray:
    """One observation per env, stacked to `(n, obs_dim)` of the space's `observation_dtype`.

    Raises:
        EnvValueError: an observation whose shape is not the space's, or not a real array.
    """
    stacked = _stacked(obs)
    if (
        stacked is None
        or stacked.shape != (len(obs), *(space.shape or ()))
        or stacked.dtype.kind not in REAL
    ):
        what = _wrong_observation(obs, space)
        raise EnvValueError(env_id, f"returned an observation {what}; its space is {space}")
    return stacked.astype(observation_dtype(space), copy=False).reshape(len(obs), -1)


def rewards(env_id: str, values: Sequence[Any]) -> np.ndarray:
    """One reward per env, as `(n,)` float64.

    Raises:
        EnvValueError: a reward that is not one real number.
    """
    stacked = _stacked(values)
    if stacked is None or stacked.shape != (len(values),) or stacked.dtype.kind not in REAL:
        bad = next((r for r in values if _real_array(r) is None or np.ndim(r) != 0), values)
        raise EnvValueError(
            env_id,
            f"returned a reward {reprlib.repr(bad)} ({type(bad).__name__}), "
            "not a scalar real number (float64)",
        )
    return stacked.astype(np.float64, copy=False)
