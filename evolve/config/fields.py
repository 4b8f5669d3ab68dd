"""Declaring a config field once: its default, type and valid range, used to validate every source.

The same rules check the arguments of Python calls (`argument`). Numpy's integers, floats and
bools stand for Python's, as a value computed in a notebook often is one.

>>> s = setting(5, low=1, doc="episodes per evaluation")
>>> s.metadata["low"]
1
"""

import math
import numbers
import re
import sys
import types
import typing
from dataclasses import field
from typing import Any

from evolve.errors import ArgumentError

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def setting(
    default: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    above: float | None = None,
    choices: tuple[str, ...] | None = None,
    allow_inf: bool = False,
    selected_only: bool = False,
    before: Any = None,
    doc: str = "",
) -> Any:
    """A dataclass field carrying its validation rules.

    Args:
        default: the value when no source sets it (lists become tuples).
        low: inclusive minimum (numbers, and each item of a list).
        high: inclusive maximum.
        above: exclusive minimum.
        choices: allowed strings.
        allow_inf: whether +-inf is a valid float.
        selected_only: in an algorithm's section, a value other than the default is an error
            unless that algorithm is the one selected (e.g. `neat.config_file`).
        before: for a key added with a default that changes results, the value that repeats
            what runs made before it existed did: a run's `config.toml` lacking the key means
            it (`validation.saved_sources`), so that old runs resume exactly. None: the default.
        doc: a short description of the key.

    """
    meta = rules(
        low=low,
        high=high,
        above=above,
        choices=choices,
        allow_inf=allow_inf,
        selected_only=selected_only,
        before=before,
        doc=doc,
    )
    if isinstance(default, (dict, list)):
        factory = (lambda d=default: dict(d)) if isinstance(default, dict) else None
        if factory is not None:
            return field(default_factory=factory, metadata=meta)
        return field(default=tuple(default), metadata=meta)
    return field(default=default, metadata=meta)


def rules(
    *,
    low: float | None = None,
    high: float | None = None,
    above: float | None = None,
    choices: tuple[str, ...] | None = None,
    allow_inf: bool = False,
    selected_only: bool = False,
    before: Any = None,
    doc: str = "",
) -> dict[str, Any]:
    """The validation rules of a field (see `setting`), as `coerce` reads them."""
    return {
        "low": low,
        "high": high,
        "above": above,
        "choices": choices,
        "allow_inf": allow_inf,
        "selected_only": selected_only,
        "before": before,
        "doc": doc,
    }


def argument(parameter: str, value: Any, kind: Any, **checks: Any) -> Any:
    """A Python call's argument, checked and converted as a config value of `kind` is.

    >>> argument("episodes", 3, int, low=1)
    3
    >>> argument("episodes", 0, int, low=1)
    Traceback (most recent call last):
    ...
    evolve.errors.ArgumentError: episodes=0: must be >= 1

    Raises:
        ArgumentError: naming the parameter, the value and the problem.
    """
    converted, problem = coerce(value, kind, rules(**checks))
    if problem:
        raise ArgumentError(parameter, value, problem)
    return converted


def _numpy_bool(value: Any) -> bool:
    """Whether `value` is a numpy bool (numpy is not imported for it: without it, none is)."""
    numpy = sys.modules.get("numpy")
    return numpy is not None and isinstance(value, numpy.bool_)


def _integer(value: Any) -> bool:
    """A whole number: an int or a numpy integer, not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _plain(value: Any) -> Any:
    """A table value as TOML can write it back (numpy scalars as Python's).

    None if it is not a number, a string, a boolean or a list of them.
    """
    if isinstance(value, (bool, str)) or _numpy_bool(value):
        return value if isinstance(value, str) else bool(value)
    if _integer(value):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    if isinstance(value, (list, tuple)):
        items = [_plain(item) for item in value]
        return None if any(item is None for item in items) else items
    return None


def check_number(value: float, meta: dict[str, Any]) -> str | None:
    """What is wrong with a number under a field's rules, or None."""
    if isinstance(value, float) and math.isnan(value):
        return "must be a number, not NaN"
    if isinstance(value, float) and math.isinf(value) and not meta["allow_inf"]:
        return "must be finite"
    if meta["low"] is not None and value < meta["low"]:
        return f"must be >= {meta['low']}"
    if meta["high"] is not None and value > meta["high"]:
        return f"must be <= {meta['high']}"
    if meta["above"] is not None and value <= meta["above"]:
        return f"must be > {meta['above']}"
    return None


def coerce(value: Any, kind: Any, meta: dict[str, Any]) -> tuple[Any, str | None]:
    """The value converted to the field's type, or an error message."""
    origin = typing.get_origin(kind)
    if origin in (typing.Union, types.UnionType):
        (kind,) = [a for a in typing.get_args(kind) if a is not type(None)]
    if kind is bool:
        if isinstance(value, bool) or _numpy_bool(value):
            return bool(value), None
        return value, "must be true or false"
    if kind is int:
        if not _integer(value):
            return value, "must be an integer"
        return int(value), check_number(int(value), meta)
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return value, "must be a number"
        return float(value), check_number(float(value), meta)
    if kind is str:
        if not isinstance(value, str):
            return value, "must be a string"
        if meta["choices"] and value not in meta["choices"]:
            return value, f"must be one of {', '.join(meta['choices'])}"
        return value, None
    if typing.get_origin(kind) is tuple:
        item_kind = typing.get_args(kind)[0]
        what = "integers" if item_kind is int else "strings"
        if not isinstance(value, (list, tuple)):
            return value, f"must be a list of {what}"
        for item in value:
            if item_kind is str:
                if not isinstance(item, str):
                    return value, "must be a list of strings"
                continue
            if not _integer(item):
                return value, "must be a list of integers"
            message = check_number(int(item), meta)
            if message:
                return value, f"each item {message}"
        return tuple(item if item_kind is str else int(item) for item in value), None
    if typing.get_origin(kind) is dict:
        if not isinstance(value, dict):
            return value, "must be a table"
        table = {key: _plain(item) for key, item in value.items()}
        if not all(isinstance(key, str) and _BARE_KEY.fullmatch(key) for key in table):
            return value, "keys must be names (letters, digits, '_' and '-')"
        if any(item is None for item in table.values()):
            return value, "values must be numbers, strings, booleans or lists"
        return table, None
    raise TypeError(f"unsupported field type {kind}")
