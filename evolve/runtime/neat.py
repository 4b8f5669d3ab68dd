"""neat-python's built-in activation and aggregation functions, as numpy array operations.

Semantics are neat-python 2.0's, in float64 like its Python floats:

- only enabled connections count, and only nodes an output needs are evaluated
  (`neat.graphs.feed_forward_layers`); links are aggregated in the genome's connection order;
- a node outputs `activation(bias + response * aggregation([value(i) * w for (i, w) in links]))`;
- a needed node without enabled incoming links (a "bias neuron") aggregates the empty list:
  0 for sum, 1 for product, 0.0 for max, min, maxabs, median and mean;
- an output that is never evaluated (possible only in a cyclic genome) reads 0.0;
- clamps follow Python's `max(lo, min(hi, z))`, which maps NaN to `hi`.

Where `activate` would raise `OverflowError` (a `square` or `cube` activation overflowing), the
outputs of that genome and observation are NaN, so a rollout marks the individual failed.

Results agree with neat-python within a few ulps of its elementary functions (numpy's `exp`,
`tanh`, ... may round differently from `math`'s). Known departures: the median of inputs that
include NaN follows numpy's sort (NaN last) rather than Python's, and Python 3.12+ sums floats
with compensation where these networks (like Python 3.11) add left to right. Only neat-python's
built-in activation and aggregation functions compile; recurrent genomes are refused.
"""

import functools
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

Array = np.ndarray

ACTIVATION_NAMES = tuple(
    "sigmoid tanh sin gauss relu elu lelu selu softplus identity clamped inv log exp abs hat "
    "square cube".split()
)
"""neat-python's built-in activations; a compiled genome stores indices into this tuple."""

AGGREGATION_NAMES = ("product", "sum", "max", "min", "maxabs", "median", "mean")
"""neat-python's built-in aggregations; a compiled genome stores indices into this tuple."""

OVERFLOWING = ("square", "cube")  # where Python's ** raises OverflowError
OVERFLOWING_CODES = [ACTIVATION_NAMES.index(name) for name in OVERFLOWING]

CONSTANT_COLUMNS = 2  # value columns 0 and 1 hold the constants 0.0 and 1.0 (padding for links)


def _clamp(z: Array, lo: float, hi: float, out: Array | None = None) -> Array:
    """Python's `max(lo, min(hi, z))`, NaN included (it becomes `hi`), for nonzero `lo` and `hi`.

    `fmin` and `fmax` return their non-NaN operand; with nonzero bounds no signed zero is at stake.
    """
    z = np.fmin(z, hi, out=out)
    return np.fmax(z, lo, out=z)


def _hat(v: Array) -> Array:
    """Python's `max(0.0, v)`."""
    return np.where(v > 0.0, v, 0.0)


_SELU_LAMBDA = 1.0507009873554804934193349852946
_SELU_LAMBDA_ALPHA = _SELU_LAMBDA * 1.6732632423543772848170429916717


def _constant(value: float) -> Array:
    """A read-only 0-d float64 array: ufuncs take one faster than a Python float."""
    array = np.array(value)
    array.flags.writeable = False
    return array


_MINUS_FIVE, _MINUS_SIXTY, _SIXTY, _ONE = (_constant(v) for v in (-5.0, -60.0, 60.0, 1.0))


def _sigmoid(z: Array) -> Array:
    """`1.0 / (1.0 + exp(-clamp(5.0 * z, -60.0, 60.0)))` computed over z (the common case).

    The exponent is `-5.0 * z` clamped with NaN going to -60.0: the same value, as the bounds are
    symmetric and negation is exact, in one operation fewer.
    """
    np.multiply(_MINUS_FIVE, z, out=z)
    np.fmin(np.fmax(z, _MINUS_SIXTY, out=z), _SIXTY, out=z)
    np.exp(z, out=z)
    return np.divide(_ONE, np.add(_ONE, z, out=z), out=z)


def _tanh(z: Array) -> Array:
    """`tanh(clamp(2.5 * z, -60.0, 60.0))` computed over z."""
    return np.tanh(_clamp(np.multiply(2.5, z, out=z), -60.0, 60.0, out=z), out=z)


# Mirrors of neat/activations.py, the same arithmetic. Each returns activation(z) and may
# overwrite z with it; square and cube leave z intact (`_Program` checks them for overflow).
ACTIVATIONS: dict[str, Callable[[Array], Array]] = {
    "sigmoid": _sigmoid,
    "tanh": _tanh,
    "sin": lambda z: np.sin(_clamp(5.0 * z, -60.0, 60.0)),
    "gauss": lambda z: np.exp(-5.0 * np.square(_clamp(z, -3.4, 3.4))),
    "relu": lambda z: np.where(z > 0.0, z, 0.0),
    "elu": lambda z: np.where(z > 0.0, z, np.exp(np.minimum(z, 0.0)) - 1),
    "lelu": lambda z: np.where(z > 0.0, z, 0.005 * z),
    "selu": lambda z: np.where(
        z > 0.0, _SELU_LAMBDA * z, _SELU_LAMBDA_ALPHA * (np.exp(np.minimum(z, 0.0)) - 1)
    ),
    "softplus": lambda z: 0.2 * np.log(1 + np.exp(_clamp(5.0 * z, -60.0, 60.0))),
    "identity": lambda z: z,
    "clamped": lambda z: _clamp(z, -1.0, 1.0),
    "inv": lambda z: np.where(z == 0.0, 0.0, 1.0 / z),  # 1/0 raises in Python; neat returns 0
    "log": lambda z: np.log(np.where(z > 1e-7, z, 1e-7)),
    "exp": lambda z: np.exp(_clamp(z, -60.0, 60.0)),
    "abs": np.abs,
    "hat": lambda z: _hat(1 - np.abs(z)),
    "square": np.square,
    "cube": lambda z: np.power(z, 3.0),
}


def _same(x: Array) -> Array:
    """The identity, as the key of plain max and min."""
    return x


def _extreme(terms: Array, count: Array, key: Callable[[Array], Array], larger: bool) -> Array:
    """Python's `max(x, key=key)` (or `min`): the first term whose key beats all earlier ones."""
    best, best_key = terms[0], key(terms[0])
    for k in range(1, len(terms)):
        term_key = key(terms[k])
        beats = term_key > best_key if larger else term_key < best_key
        take = (k < count) & beats
        best, best_key = np.where(take, terms[k], best), np.where(take, term_key, best_key)
    return best


def _sum(terms: Array, count: Array, out: Array) -> None:
    """Python's sum: 0 + x0 + x1 + ... left to right (padding adds +0.0)."""
    if out.size == 1:  # numpy reduces (K, 1, 1) terms along K, pairwise: not left to right
        np.copyto(out, functools.reduce(np.add, terms, 0.0))
    else:  # the rows of terms are added elementwise, in order
        np.add.reduce(terms, axis=0, out=out, initial=0.0)


def _product(terms: Array, count: Array, out: Array) -> None:
    """functools.reduce(mul, x, 1.0): 1.0 * x0 * x1 ... left to right (padding: * 1.0)."""
    np.multiply.reduce(terms, axis=0, out=out)


def _mean(terms: Array, count: Array, out: Array) -> None:
    """The sum over the count (neat's mean), 0.0 for no links."""
    _sum(terms, count, out)
    np.copyto(out, np.where(count > 0, out / np.maximum(count, 1), 0.0))


def _median(terms: Array, count: Array) -> Array:
    # neat's median2: the middle term, the mean of the two middle ones for an even count.
    live = np.arange(len(terms))[:, None, None] < count
    # Padding is NaN, which sorts after every real term, NaN included: the middle terms do not
    # depend on how many links the genomes stacked with this one have.
    # A stable sort, too: an unstable one orders -0.0 and 0.0 by the length of the lane.
    ordered = np.sort(np.where(live, terms, np.nan), axis=0, kind="stable")
    nodes = np.arange(terms.shape[1])
    low = ordered[(count[:, 0] - 1) // 2, nodes]
    high = ordered[count[:, 0] // 2, nodes]
    return np.where(count % 2 == 1, low, (low + high) / 2.0)


# Mirrors of neat/aggregations.py on `terms` (K, m, E): K links (padded) of m nodes, with `count`
# (m, 1) real links per node. Each writes the aggregate into `out` (m, E) and may overwrite
# `terms`. An empty list gives 0.0 (product: 1.0, sum: 0).
AGGREGATIONS: dict[str, Callable[[Array, Array, Array], object]] = {
    "product": _product,
    "sum": _sum,
    "max": lambda t, c, out: np.copyto(out, np.where(c > 0, _extreme(t, c, _same, True), 0.0)),
    "min": lambda t, c, out: np.copyto(out, np.where(c > 0, _extreme(t, c, _same, False), 0.0)),
    "maxabs": lambda t, c, out: np.copyto(out, np.where(c > 0, _extreme(t, c, np.abs, True), 0.0)),
    "median": lambda t, c, out: np.copyto(out, np.where(c > 0, _median(t, c), 0.0)),
    "mean": _mean,
}


FIELDS = tuple(
    "node_key layer activation aggregation bias response link_ptr link_src link_weight "
    "output_col".split()
)
"""The arrays of a compiled genome (see `evolve.algorithms.neat.genome.CompiledGenome`)."""
DTYPES = {"bias": np.float64, "response": np.float64, "link_weight": np.float64}  # others int64


def check_network(n_inputs: int, arrays: dict[str, Array]) -> None:
    """Raise ValueError unless the arrays describe a network that reads only computed values."""
    n = len(arrays["node_key"])
    for name in FIELDS:
        value, dtype = arrays[name], DTYPES.get(name, np.int64)
        if not isinstance(value, np.ndarray) or value.ndim != 1 or value.dtype != dtype:
            raise ValueError(f"compiled genome: {name} must be a 1-d {dtype.__name__} array")
    for name in DTYPES:
        if not np.isfinite(arrays[name]).all():
            raise ValueError(f"compiled genome: {name} must be finite")
    sizes = {len(arrays[f]) for f in ("layer", "activation", "aggregation", "bias", "response")}
    ptr, src, layer = arrays["link_ptr"], arrays["link_src"], arrays["layer"]
    if sizes != {n} or len(ptr) != n + 1:
        raise ValueError("compiled genome: per-node arrays differ in length")
    if ptr[0] != 0 or np.any(np.diff(ptr) < 0) or ptr[-1] != len(src):
        raise ValueError("compiled genome: link_ptr does not delimit link_src and link_weight")
    if len(src) != len(arrays["link_weight"]):
        raise ValueError("compiled genome: link_ptr does not delimit link_src and link_weight")
    if n and (layer[0] < 0 or np.any(np.diff(layer) < 0)):
        raise ValueError("compiled genome: layers must be nonnegative and nondecreasing")
    activation, aggregation = arrays["activation"], arrays["aggregation"]
    if np.any((activation < 0) | (activation >= len(ACTIVATION_NAMES))) or np.any(
        (aggregation < 0) | (aggregation >= len(AGGREGATION_NAMES))
    ):
        raise ValueError("compiled genome: unknown activation or aggregation code")
    first_node = CONSTANT_COLUMNS + n_inputs
    cols = first_node + n
    if n_inputs < 0 or np.any((src < 0) | (src >= cols)):
        raise ValueError("compiled genome: a link reads a column that does not exist")
    if np.any((arrays["output_col"] < 0) | (arrays["output_col"] >= cols)):
        raise ValueError("compiled genome: an output reads a column that does not exist")
    reader = np.repeat(np.arange(n), np.diff(ptr))
    from_node = src >= first_node
    if np.any(layer[src[from_node] - first_node] >= layer[reader[from_node]]):
        raise ValueError("compiled genome: a link reads a node of the same or a later layer")


class _Node(NamedTuple):
    """What a node computes: `activation(bias + response * aggregation(links))`."""

    activation: str
    aggregation: str
    bias: Array  # (1, 1)
    response: Array  # (1, 1)
    src: Array  # (K,) columns read
    weight: Array  # (K, 1, 1)
    links: Array  # (1, 1) real links


class Network:
    """One compiled genome's network, evaluated node by node on a batch of observations.

    Each node computes what `evolve.algorithms.neat.network.NEATNetworks` computes for it among
    stacked genomes (the same operations in the same order, its links unpadded), so the outputs
    are the same bits.
    """

    def __init__(self, n_inputs: int, arrays: dict[str, Array]) -> None:
        """The network of `check_network`-valid arrays."""
        check_network(n_inputs, arrays)
        self.n_inputs = n_inputs
        ptr = arrays["link_ptr"]
        self._nodes = [
            _Node(
                ACTIVATION_NAMES[int(arrays["activation"][j])],
                AGGREGATION_NAMES[int(arrays["aggregation"][j])],
                arrays["bias"][j : j + 1, None],
                arrays["response"][j : j + 1, None],
                *self._links(arrays, int(ptr[j]), int(ptr[j + 1]), int(arrays["aggregation"][j])),
            )
            for j in range(len(arrays["node_key"]))
        ]
        self._out_cols = arrays["output_col"]

    @staticmethod
    def _links(arrays: dict[str, Array], a: int, b: int, aggregation: int) -> tuple[Array, ...]:
        """A node's columns read `(K,)`, weights `(K, 1, 1)` and count `(1, 1)`.

        A node without links reads one padding link (the constant 1.0 times 1.0 for a product,
        0.0 times 0.0 otherwise), as the stacked networks do.
        """
        src, weight = arrays["link_src"][a:b], arrays["link_weight"][a:b]
        if b == a:
            product = AGGREGATION_NAMES[aggregation] == "product"
            src = np.array([1 if product else 0])
            weight = np.array([1.0 if product else 0.0])
        return src, weight[:, None, None], np.array([[b - a]])

    def outputs(self, obs: Array) -> Array:
        """Outputs `(N, n_outputs)` float64 for observations `(N, n_inputs)` (cast to float64)."""
        obs = np.asarray(obs, dtype=np.float64)
        episodes = obs.shape[0]
        values = np.zeros((CONSTANT_COLUMNS + self.n_inputs + len(self._nodes), episodes))
        values[1] = 1.0
        values[CONSTANT_COLUMNS : CONSTANT_COLUMNS + self.n_inputs] = obs.T
        raised = np.zeros((1, episodes), dtype=bool)
        col = CONSTANT_COLUMNS + self.n_inputs
        with np.errstate(all="ignore"):  # inf and NaN propagate as in Python floats
            for activation, aggregation, bias, response, src, weight, links in self._nodes:
                terms = values.take(src, axis=0)[:, None, :]
                np.multiply(terms, weight, out=terms)
                block = values[col : col + 1]
                AGGREGATIONS[aggregation](terms, links, block)
                np.multiply(response, block, out=block)
                np.add(bias, block, out=block)
                y = ACTIVATIONS[activation](block)
                if activation in OVERFLOWING:
                    raised |= np.isinf(y) & np.isfinite(block)
                if y is not block:
                    block[...] = y
                col += 1
        out = values[self._out_cols].T.copy()
        out[raised[0]] = np.nan
        return out
