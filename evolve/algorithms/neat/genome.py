"""neat-python genomes compiled to plain arrays, one genome at a time or packed in batches.

`compile_genome(genome, config)` lists, as plain arrays, what `neat.nn.FeedForwardNetwork.create`
would evaluate: the nodes in layer order, each with its activation, aggregation, bias, response and
incoming links. A `CompiledGenome` holds only numpy arrays and ints, so it can be shipped to worker
processes and saved to `.npz` files loaded with `allow_pickle=False`. A `GenomeBatch` packs many
into one set of arrays, which is how candidates travel to workers.
"""

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from neat.graphs import feed_forward_layers

from evolve.algorithms.neat.functions import ACTIVATION_CODES, AGGREGATION_CODES
from evolve.runtime.neat import CONSTANT_COLUMNS, check_network
from evolve.runtime.neat import DTYPES as _DTYPES
from evolve.runtime.neat import FIELDS as _FIELDS

Array = np.ndarray


@dataclass(frozen=True, eq=False)
class CompiledGenome:
    """One genome's feed-forward network as plain arrays (1-d, int64 or float64).

    Values live in columns: 0 and 1 hold the constants 0.0 and 1.0, `2 + i` holds input `i`
    (neat-python's input key `-1 - i`), and `2 + n_inputs + j` holds evaluated node `j`. Nodes are
    listed in evaluation order, layer by layer.

    Attributes:
        n_inputs: number of network inputs.
        node_key: `(N,)` neat-python key of each evaluated node.
        layer: `(N,)` nondecreasing layer of each node; a node reads only inputs and earlier layers.
        activation: `(N,)` index into `ACTIVATION_NAMES`.
        aggregation: `(N,)` index into `AGGREGATION_NAMES`.
        bias: `(N,)` float64.
        response: `(N,)` float64.
        link_ptr: `(N + 1,)` node `j`'s links are `link_ptr[j]:link_ptr[j + 1]`, in aggregation order.
        link_src: `(M,)` column each link reads.
        link_weight: `(M,)` float64 weight of each link.
        output_col: `(n_outputs,)` column of each output (0, the constant 0.0, if never evaluated).

    """

    n_inputs: int
    node_key: Array
    layer: Array
    activation: Array
    aggregation: Array
    bias: Array
    response: Array
    link_ptr: Array
    link_src: Array
    link_weight: Array
    output_col: Array

    def validate(self) -> None:
        """Raise ValueError unless the arrays describe a network that reads only computed values.

        `from_arrays` validates what it loads; `compile_genome`'s output is valid by construction.
        """
        check_network(self.n_inputs, {name: getattr(self, name) for name in _FIELDS})

    @property
    def n_outputs(self) -> int:
        """Number of network outputs."""
        return len(self.output_col)

    def to_arrays(self) -> dict[str, Array]:
        """The genome as named arrays, for `numpy.savez` (`from_arrays` reads them back)."""
        arrays = {name: getattr(self, name) for name in _FIELDS}
        arrays["n_inputs"] = np.array(self.n_inputs, dtype=np.int64)
        return arrays

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, Array]) -> "CompiledGenome":
        """Rebuild a genome from `to_arrays` output, validating it."""
        missing = {"n_inputs", *_FIELDS} - set(arrays)
        if missing:
            raise ValueError(f"compiled genome: missing arrays {sorted(missing)}")
        fields = {}
        for name in _FIELDS:
            value, dtype = np.asarray(arrays[name]), _DTYPES.get(name, np.int64)
            if not np.can_cast(value.dtype, dtype, "same_kind"):
                raise ValueError(f"compiled genome: {name} must be a {dtype.__name__} array")
            fields[name] = np.ascontiguousarray(value, dtype=dtype)
        genome = cls(n_inputs=int(arrays["n_inputs"]), **fields)
        genome.validate()
        return genome


NODE_FIELDS = _FIELDS[:6]  # one value per node
_LINK_FIELDS = ("link_src", "link_weight")  # one value per link


def _ranges(starts: Array, counts: Array) -> Array:
    """The indices `starts[i] + 0, 1, ..., counts[i] - 1`, for every i in turn."""
    ends = np.cumsum(counts)
    return np.repeat(starts - ends + counts, counts) + np.arange(ends[-1] if len(ends) else 0)


@dataclass(frozen=True, eq=False)
class GenomeBatch:
    """Compiled genomes packed field by field: one array per field for the whole batch.

    This is what workers are sent. It pickles as a dozen arrays however many genomes it holds,
    where a list of `CompiledGenome`s pickles a dozen arrays per genome (2.1 ms to pickle 75
    CartPole genomes, 1.1 ms to unpickle them); it is also what `NEATNetworks` stacks.

    Attributes:
        n_inputs: number of network inputs.
        node_ptr: `(P + 1,)` genome g's nodes are `node_ptr[g]:node_ptr[g + 1]` of the node arrays.
        node_key, layer, activation, aggregation, bias, response: `(N,)` the genomes' per-node
            arrays (as in `CompiledGenome`), one after another.
        degree: `(N,)` links of each node.
        link_src, link_weight: `(M,)` the nodes' links, node after node (columns stay local to
            each genome, as in `CompiledGenome`).
        output_col: `(P, n_outputs)` each genome's output columns.
    """

    n_inputs: int
    node_ptr: Array
    node_key: Array
    layer: Array
    activation: Array
    aggregation: Array
    bias: Array
    response: Array
    degree: Array
    link_src: Array
    link_weight: Array
    output_col: Array

    @classmethod
    def pack(cls, genomes: Sequence[CompiledGenome]) -> "GenomeBatch":
        """One batch of the genomes, in order; they must share their input and output counts."""
        if not genomes:
            raise ValueError("a batch of NEAT genomes needs at least one genome")
        n_inputs, n_outputs = genomes[0].n_inputs, genomes[0].n_outputs
        if any((g.n_inputs, g.n_outputs) != (n_inputs, n_outputs) for g in genomes):
            raise ValueError("stacked NEAT genomes must share their numbers of inputs and outputs")
        fields = {
            name: np.concatenate([getattr(g, name) for g in genomes])
            for name in NODE_FIELDS + _LINK_FIELDS
        }
        return cls(
            n_inputs=n_inputs,
            node_ptr=np.concatenate([[0], np.cumsum([len(g.node_key) for g in genomes])]),
            degree=np.concatenate([np.diff(g.link_ptr) for g in genomes]),
            output_col=np.stack([g.output_col for g in genomes]),
            **fields,
        )

    def __len__(self) -> int:
        return len(self.node_ptr) - 1

    def __iter__(self) -> Iterator["CompiledGenome"]:
        return (self[i] for i in range(len(self)))

    @property
    def n_outputs(self) -> int:
        """Number of network outputs."""
        return int(self.output_col.shape[1])

    def __getitem__(self, index: int | slice) -> Any:
        """Genome `index` as a `CompiledGenome`, or the batch of a slice of the genomes."""
        if isinstance(index, slice):
            return self.take(np.arange(len(self))[index])
        index = range(len(self))[index]  # negative indices count from the end; IndexError
        a, b = self.node_ptr[index], self.node_ptr[index + 1]
        links = np.concatenate([[0], np.cumsum(self.degree[a:b])])
        first = int(self.degree[:a].sum())
        fields = {name: getattr(self, name)[a:b] for name in NODE_FIELDS}
        return CompiledGenome(
            n_inputs=self.n_inputs,
            link_ptr=links,
            link_src=self.link_src[first : first + links[-1]],
            link_weight=self.link_weight[first : first + links[-1]],
            output_col=self.output_col[index],
            **fields,
        )

    def take(self, rows: Array) -> "GenomeBatch":
        """The batch of the given genomes, in the given order."""
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        counts = np.diff(self.node_ptr)[rows]
        nodes = _ranges(self.node_ptr[rows], counts)
        first_link = np.cumsum(self.degree) - self.degree
        links = _ranges(first_link[nodes], self.degree[nodes])
        fields = {name: getattr(self, name)[nodes] for name in NODE_FIELDS}
        fields |= {name: getattr(self, name)[links] for name in _LINK_FIELDS}
        return GenomeBatch(
            n_inputs=self.n_inputs,
            node_ptr=np.concatenate([[0], np.cumsum(counts)]),
            degree=self.degree[nodes],
            output_col=self.output_col[rows],
            **fields,
        )


def _builtin(kind: str, defs: Any, name: str, node: int) -> int:
    """The code of the function `defs` registers as `name`; ValueError unless it is a built-in."""
    code = (ACTIVATION_CODES if kind == "activation" else AGGREGATION_CODES).get(defs.get(name))
    if code is None:
        raise ValueError(
            f"NEAT node {node} uses the custom {kind} function {name!r}; only neat-python's "
            f"built-in {kind} functions can be compiled"
        )
    return code


def compile_genome(genome: Any, config: Any) -> CompiledGenome:
    """Compile a genome exactly as `neat.nn.FeedForwardNetwork.create(genome, config)` reads it.

    Args:
        genome: a neat-python genome with `nodes` and `connections` (e.g. `neat.DefaultGenome`).
        config: the `neat.Config` (its `genome_config` is what is read).

    Returns:
        The genome's network as arrays.

    Raises:
        ValueError: for a recurrent config, a custom activation or aggregation function, or a
            connection to a node the genome lacks.

    """
    gc = config.genome_config
    if not gc.feed_forward:
        raise ValueError(
            "recurrent NEAT genomes (feed_forward = False) are not supported: set "
            "feed_forward = True in the genome section; only neat.nn.FeedForwardNetwork "
            "networks are compiled"
        )
    inputs, outputs = list(gc.input_keys), list(gc.output_keys)
    enabled = [cg.key for cg in genome.connections.values() if cg.enabled]
    layers, required = feed_forward_layers(inputs, outputs, enabled)
    sources = required | set(inputs)
    links: dict[int, list[tuple[int, float]]] = {}
    for i, o in enabled:
        if i in sources:
            links.setdefault(o, []).append((i, genome.connections[i, o].weight))

    col = {key: CONSTANT_COLUMNS + n for n, key in enumerate(inputs)}
    order = [(depth, key) for depth, keys in enumerate(layers) for key in sorted(keys)]
    for j, (_, key) in enumerate(order):
        col[key] = CONSTANT_COLUMNS + len(inputs) + j
    agg_defs = gc.aggregation_function_defs
    activation, aggregation, bias, response, ptr, src, weight = [], [], [], [], [0], [], []
    for _, key in order:
        node = genome.nodes.get(key)
        if node is None:
            raise ValueError(f"NEAT genome {genome.key}: a connection leads to missing node {key}")
        activation.append(_builtin("activation", gc.activation_defs, node.activation, key))
        aggregation.append(_builtin("aggregation", agg_defs, node.aggregation, key))
        bias.append(node.bias)
        response.append(node.response)
        for i, w in links.get(key, []):
            src.append(col[i])
            weight.append(w)
        ptr.append(len(src))
    return CompiledGenome(
        n_inputs=len(inputs),
        node_key=np.array([key for _, key in order], dtype=np.int64),
        layer=np.array([depth for depth, _ in order], dtype=np.int64),
        activation=np.array(activation, dtype=np.int64),
        aggregation=np.array(aggregation, dtype=np.int64),
        bias=np.array(bias, dtype=np.float64),
        response=np.array(response, dtype=np.float64),
        link_ptr=np.array(ptr, dtype=np.int64),
        link_src=np.array(src, dtype=np.int64),
        link_weight=np.array(weight, dtype=np.float64),
        output_col=np.array([col.get(key, 0) for key in outputs], dtype=np.int64),
    )
