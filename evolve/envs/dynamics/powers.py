"""`x ** 2` on arrays, bit for bit as gymnasium's numpy scalars compute it, on every CPU.

A numpy scalar's `x ** 2` is the C library's `pow(x, 2)` (`powf` for float32), which is not always
the correctly rounded `x * x`: glibc's is accurate to 0.54 ulp, not 0.5, so about 1 value in 1,300
differs in the last bit. numpy's array kernel for `np.power` is that same `pow`, element by element,
on most CPUs; but numpy's Linux wheels run Intel's SVML `pow` on CPUs with AVX-512, which rounds
differently again (on an AMD EPYC with AVX-512, numpy 2.0-2.4: 2.7% of float64 squares, 10% of
float32 ones). Three ways to compute it, each giving the scalar's bits where it is valid:

- `kernel`: `np.power` with an exponent array (an exponent array keeps numpy from its `x * x` fast
  path). Valid where numpy's kernel is the C library's `pow`.
- `split`: the exact square `hi + lo` (Dekker's product; for float32 the float64 square, which is
  exact), then `hi`, the correctly rounded square, for every element whose exact square lies
  farther than `TIE_WINDOW` ulp from a rounding tie, and the scalar `**` for the few that lie closer
  (about 6% of float64 squares, 10% of float32 ones). Valid where `pow` is accurate to within
  `1 - TIE_WINDOW` ulp on `SPLIT_RANGE`: glibc's and musl's (Arm's code) to 0.515 ulp (float64, for
  squares in 2^-128..2^128) and 0.541 ulp (float32, for squares in 2^-16..2^16), by their
  published error bounds. Squares outside the range take the scalar `**` too.
- `scalar`: the scalar `**`, element by element: always valid, and slow (about 100 ns a value).

The first call for a dtype probes: the first of `kernel` and `split` that gives the scalar's bits on
the probe values (random values, and values next to the split's window) is used from then on, else
`scalar`. `use(way)` forces one (the tests run each); `chosen()` says which were picked.
"""

from collections.abc import Callable
from typing import Any

import numpy as np

Square = Callable[[np.ndarray], np.ndarray]

TIE_WINDOW: dict[type, float] = {np.float64: 0.47, np.float32: 0.45}
"""Elements whose exact square lies within this many ulp of a tie go to the scalar path."""
SPLIT_RANGE: dict[type, tuple[float, float]] = {
    np.float64: (2.0**-128, 2.0**128),
    np.float32: (2.0**-16, 2.0**16),
}
"""Squares the split path computes itself; the others go to the scalar path."""
_VELTKAMP = 134217729.0  # 2^27 + 1: splits a float64 into two halves whose products are exact
_TWOS: dict[np.dtype[Any], np.ndarray] = {}


def scalar_square(x: np.ndarray) -> np.ndarray:
    """The numpy scalar's `v ** 2` for each element `v` of `x`: the reference."""
    return np.array([v**2 for v in x.ravel()], dtype=x.dtype).reshape(x.shape)


def kernel_square(x: np.ndarray) -> np.ndarray:
    """`np.power(x, 2)` by numpy's array kernel (an exponent array of 2s, kept per dtype)."""
    twos = _TWOS.get(x.dtype)
    if twos is None or twos.size < x.size:
        twos = _TWOS[x.dtype] = np.full(max(x.size, 1024), 2, dtype=x.dtype)
    return np.power(x, twos[: x.size].reshape(x.shape))


def _exact_square(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`hi`, the correctly rounded square of each element, and `lo`, the float64 rest."""
    if x.dtype == np.float32:
        wide = x.astype(np.float64)
        exact = wide * wide  # 24-bit halves: the float64 product is exact
        hi = exact.astype(np.float32)
        return hi, exact - hi
    hi = x * x
    c = x * _VELTKAMP
    head = c - (c - x)
    tail = x - head
    return hi, ((head * head - hi) + 2.0 * head * tail) + tail * tail


def split_square(x: np.ndarray) -> np.ndarray:
    """The scalar `v ** 2` of each element: the exact square's rounding, or `pow` near a tie."""
    kind = x.dtype.type
    hi, lo = _exact_square(x)
    ulp = hi - np.nextafter(hi, hi.dtype.type(0))  # the smaller of the two spacings around hi
    near = np.abs(lo) > TIE_WINDOW[kind] * ulp
    low, high = SPLIT_RANGE[kind]
    if hi.size and (hi.min() < low or hi.max() > high):
        near |= (hi < low) | (hi > high)
    if near.any():
        where = np.flatnonzero(near)
        hi.flat[where] = [v**2 for v in x.flat[where]]
    return hi


WAYS: dict[str, Square] = {"kernel": kernel_square, "split": split_square, "scalar": scalar_square}
_chosen: dict[type, str] = {}


def probe_values(kind: type) -> np.ndarray:
    """Squares that tell the ways apart: random values, and values just outside the tie window."""
    rng = np.random.default_rng(20261220)
    spread: np.ndarray = np.concatenate(
        [rng.standard_normal(2048) * 10, rng.uniform(-4 * np.pi, 4 * np.pi, 2048)]
    ).astype(kind)
    many: np.ndarray = (rng.standard_normal(40_000) * 3).astype(kind)
    hi, lo = _exact_square(many)
    ulp = (hi - np.nextafter(hi, hi.dtype.type(0))).astype(np.float64)
    share = np.abs(lo) / ulp
    edge = many[(share > TIE_WINDOW[kind] - 0.1) & (share <= TIE_WINDOW[kind])]
    return np.concatenate([spread, edge])


def _agrees(way: Square, x: np.ndarray, expected: np.ndarray) -> bool:
    got = way(x)
    return got.dtype == expected.dtype and got.tobytes() == expected.tobytes()


def probe(kind: type) -> str:
    """The first way that gives the scalar's bits for this CPU, numpy and C library."""
    x = probe_values(kind)
    expected = scalar_square(x)
    for name in ("kernel", "split"):
        if _agrees(WAYS[name], x, expected):
            return name
    return "scalar"


def pow2(x: np.ndarray) -> np.ndarray:
    """`x ** 2` as a numpy scalar of x's dtype (float32 or float64) computes it, for each element.

    For finite squares; `x` is not changed.
    """
    kind = x.dtype.type
    name = _chosen.get(kind)
    if name is None:
        name = _chosen[kind] = probe(kind)
    return WAYS[name](x)


def use(way: str | None) -> None:
    """Force one way for every dtype (None: probe again at the next call)."""
    if way is not None and way not in WAYS:
        raise ValueError(f"no way {way!r} to square; the ways are {', '.join(WAYS)}")
    _chosen.clear()
    if way is not None:
        _chosen.update(dict.fromkeys((np.float64, np.float32), way))


def chosen() -> dict[str, str]:
    """The way used for each dtype (probed now if not yet), e.g. {"float64": "split", ...}."""
    for kind in (np.float64, np.float32):
        if kind not in _chosen:
            _chosen[kind] = probe(kind)
    return {np.dtype(kind).name: name for kind, name in _chosen.items()}
