"""Compiled NEAT genomes stacked into one batched numpy program, and the actor that plays them.

`NEATNetworks` stacks compiled genomes into one program and maps observations `(P, E, n_inputs)`
to outputs `(P, E, n_outputs)`: layer `l` of every genome is evaluated together, with a few numpy
operations per (layer, aggregation) and (layer, activation) pair, whatever P and E are. Each row
reads only its own columns, and the reductions over a node's links (padded to the longest in its
layer) are ordered so that padding changes nothing: a row's result does not depend on what else
is stacked with it. The program computes in place in buffers it keeps from call to call for
the same E, which its subsets share: use a `NEATNetworks` and its subsets from one thread at a
time. `NEATActor` turns the outputs into actions with an `ActionHead`, as `MLPActor` does.
"""

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from evolve.algorithms.neat.genome import NODE_FIELDS, CompiledGenome, GenomeBatch
from evolve.policies.heads import ActionHead
from evolve.runtime.neat import (
    ACTIVATION_NAMES,
    ACTIVATIONS,
    AGGREGATION_NAMES,
    AGGREGATIONS,
    CONSTANT_COLUMNS,
    OVERFLOWING,
    OVERFLOWING_CODES,
)

Array = np.ndarray


@dataclass(frozen=True)
class _Group:
    """The nodes of one layer sharing an aggregation, with their links padded to K."""

    aggregation: str
    rows: Array | slice  # (m,) rows within the layer; a slice when they are consecutive
    src: Array  # (K, m) columns read (padding reads a constant)
    weight: Array  # (K, m, 1), or (K, m, E) once widened
    count: Array  # (m, 1) real links per node


@dataclass(frozen=True)
class _Layer:
    """One layer of every stacked genome; its nodes' values go to columns start:start + m."""

    start: int
    bias: Array  # (m, 1), or (m, E) once widened
    response: Array  # (m, 1), or (m, E) once widened
    genome: Array  # (m,) stacked genome of each node
    groups: list[_Group]
    activations: list[tuple[str, int, int]]  # rows a:b of the layer share an activation

    def widen(self, episodes: int) -> "_Layer":
        """The layer with its parameters repeated for each of E episodes.

        numpy broadcasts an (m, 1) operand over (m, E) in inner loops of E elements; (m, E)
        operands take one contiguous loop, several times faster for a few episodes.
        """
        groups = [replace(g, weight=np.repeat(g.weight, episodes, axis=-1)) for g in self.groups]
        bias, response = (np.repeat(a, episodes, axis=-1) for a in (self.bias, self.response))
        return replace(self, bias=bias, response=response, groups=groups)

    def evaluate(self, values: Array, raised: Array | None) -> None:
        """Compute the layer's columns of `values` (n_cols, E), in place, from earlier columns.

        Where a square or cube overflows, the node's genome is marked in `raised` (n, E).
        """
        block = values[self.start : self.start + len(self.bias)]
        for g in self.groups:
            terms = values.take(g.src, axis=0)
            np.multiply(terms, g.weight, out=terms)
            scattered = not isinstance(g.rows, slice)
            out = np.empty(terms.shape[1:]) if scattered else block[g.rows]
            AGGREGATIONS[g.aggregation](terms, g.count, out)
            if scattered:
                block[g.rows] = out
        np.multiply(self.response, block, out=block)
        np.add(self.bias, block, out=block)  # z = bias + response * aggregate
        for name, a, b in self.activations:
            z = block[a:b]
            y = ACTIVATIONS[name](z)
            if raised is not None and name in OVERFLOWING:  # Python's ** raises OverflowError
                np.logical_or.at(raised, self.genome[a:b], np.isinf(y) & np.isfinite(z))
            if y is not z:
                z[...] = y


def _group(
    name: str, rows: Array, nodes: Array, deg: Array, ptr: Array, src: Array, w: Array
) -> _Group:
    """The links of `nodes` as (K, m) arrays; padding adds exact zeros (multiplies by exact ones)."""
    m, d = len(nodes), deg[nodes]
    k_max = max(1, int(d.max(initial=0)))
    pad_col, pad_weight = (1, 1.0) if name == "product" else (0, 0.0)
    src_pad = np.full((k_max, m), pad_col, dtype=np.int64)
    w_pad = np.full((k_max, m), pad_weight)
    node = np.repeat(np.arange(m), d)
    k = np.arange(d.sum()) - np.repeat(np.cumsum(d) - d, d)
    link = np.repeat(ptr[nodes], d) + k
    src_pad[k, node] = src[link]
    w_pad[k, node] = w[link]
    consecutive = rows[-1] - rows[0] + 1 == m
    at = slice(int(rows[0]), int(rows[-1]) + 1) if consecutive else rows
    return _Group(name, at, src_pad, w_pad[:, :, None], d[:, None])


@dataclass(frozen=True)
class _Workspace:
    """A program's arrays for E episodes, reused from step to step."""

    values: Array  # (n_cols, E); columns 0 and 1 hold the constants
    layers: list[_Layer]  # widened to E episodes
    inputs: Array  # (n, E, n_inputs) where each input is in values.reshape(-1)
    outputs: Array  # (n, E, n_outputs) where each output is in values.reshape(-1)


@dataclass(frozen=True)
class _Program:
    """Stacked genomes: value columns, layers, and the columns `(P, n_outputs)` of the outputs.

    `run` reuses one workspace (the value columns and the layers widened to E episodes) from step
    to step, so a program, and every `NEATNetworks` view of it, serves one thread at a time.
    """

    n: int
    n_inputs: int
    n_cols: int
    layers: list[_Layer]
    out_cols: Array
    overflows: bool  # some node's activation is square or cube
    _workspaces: dict[int, _Workspace] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    def workspace(self, episodes: int) -> _Workspace:
        """The arrays for E episodes, made on first use (and kept while E stays the same)."""
        if episodes not in self._workspaces:
            self._workspaces.clear()  # keep one: the episode count rarely changes
            values = np.zeros((self.n_cols, episodes))
            values[1] = 1.0
            episode = np.arange(episodes)[:, None]
            rows = np.arange(self.n)[:, None, None]
            inputs = CONSTANT_COLUMNS + rows * self.n_inputs + np.arange(self.n_inputs)
            self._workspaces[episodes] = _Workspace(
                values,
                [layer.widen(episodes) for layer in self.layers],
                inputs * episodes + episode,
                self.out_cols[:, None, :] * episodes + episode,
            )
        return self._workspaces[episodes]

    def run(self, obs: Array, rows: Array, inputs: Array, outputs: Array) -> Array:
        """Outputs `(P, E, n_outputs)` of rows `rows` for float64 observations `(P, E, n_inputs)`.

        `inputs` and `outputs` are the workspace's, at `rows`. The other rows are evaluated too, on
        whatever inputs they last had; no row reads another's columns.
        """
        space = self.workspace(obs.shape[1])
        flat = space.values.reshape(-1)
        flat[inputs] = obs
        raised = np.zeros((self.n, obs.shape[1]), dtype=bool) if self.overflows else None
        with np.errstate(all="ignore"):  # inf and NaN propagate as in Python floats
            for layer in space.layers:
                layer.evaluate(space.values, raised)
        out = flat[outputs]
        if raised is not None:  # where neat-python would raise
            out[raised[rows]] = np.nan
        return out


def _stack(batch: GenomeBatch) -> _Program:
    """Merge genomes into one program evaluating layer `l` of every genome together."""
    p, n_in = len(batch), batch.n_inputs
    node_offset = batch.node_ptr
    n_nodes = np.diff(node_offset)
    cat = {name: getattr(batch, name) for name in NODE_FIELDS[1:]}
    deg = batch.degree
    ptr = np.concatenate([[0], np.cumsum(deg)])
    node_genome = np.repeat(np.arange(p), n_nodes)

    # Columns: constants, inputs genome by genome, then nodes by layer and activation.
    first_node = CONSTANT_COLUMNS + p * n_in
    order = np.lexsort((cat["activation"], cat["layer"]))
    column = np.empty(len(order), dtype=np.int64)
    column[order] = first_node + np.arange(len(order))

    def to_global(local: Array, genome: Array) -> Array:
        out = local.copy()
        is_input = (local >= CONSTANT_COLUMNS) & (local < CONSTANT_COLUMNS + n_in)
        out[is_input] += genome[is_input] * n_in
        is_node = local >= CONSTANT_COLUMNS + n_in
        out[is_node] = column[
            node_offset[genome[is_node]] + local[is_node] - CONSTANT_COLUMNS - n_in
        ]
        return out

    src = to_global(batch.link_src, np.repeat(node_genome, deg))
    weight = batch.link_weight
    out_local = batch.output_col
    out_cols = to_global(out_local, np.repeat(np.arange(p), out_local.shape[1]).reshape(p, -1))

    layers = []
    sorted_layer = cat["layer"][order]
    n_layers = int(sorted_layer[-1]) + 1 if len(order) else 0
    bounds = np.searchsorted(sorted_layer, np.arange(n_layers + 1))
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        if a == b:  # a layer no genome has
            continue
        nodes = order[a:b]
        groups = []
        for code in np.unique(cat["aggregation"][nodes]):
            rows = np.flatnonzero(cat["aggregation"][nodes] == code)
            groups.append(_group(AGGREGATION_NAMES[code], rows, nodes[rows], deg, ptr, src, weight))
        codes = cat["activation"][nodes]
        cuts = [0, *(np.flatnonzero(np.diff(codes)) + 1), len(nodes)]
        runs = [
            (ACTIVATION_NAMES[codes[s]], int(s), int(t))
            for s, t in zip(cuts[:-1], cuts[1:], strict=True)
        ]
        layers.append(
            _Layer(
                int(a) + first_node,
                cat["bias"][nodes, None],
                cat["response"][nodes, None],
                node_genome[nodes],
                groups,
                runs,
            )
        )
    overflows = bool(np.isin(cat["activation"], OVERFLOWING_CODES).any())
    return _Program(p, n_in, first_node + len(order), layers, out_cols, overflows)


class NEATNetworks:
    """Compiled genomes stacked into one program, evaluated together.

    >>> import numpy as np
    >>> g = CompiledGenome(  # output 0 = identity(0.5 + 1.0 * (2 * x0 + -1 * x1))
    ...     n_inputs=2, node_key=np.array([0]), layer=np.array([0]),
    ...     activation=np.array([ACTIVATION_NAMES.index("identity")]),
    ...     aggregation=np.array([AGGREGATION_NAMES.index("sum")]),
    ...     bias=np.array([0.5]), response=np.array([1.0]), link_ptr=np.array([0, 2]),
    ...     link_src=np.array([2, 3]), link_weight=np.array([2.0, -1.0]), output_col=np.array([4]))
    >>> NEATNetworks([g, g]).outputs(np.array([[[1.0, 1.0]], [[0.0, 3.0]]])).tolist()
    [[[1.5]], [[-2.5]]]
    """

    def __init__(self, genomes: "Sequence[CompiledGenome] | GenomeBatch") -> None:
        """Stack the genomes (all with the same numbers of inputs and outputs)."""
        batch = genomes if isinstance(genomes, GenomeBatch) else GenomeBatch.pack(genomes)
        if not len(batch):
            raise ValueError("NEATNetworks needs at least one genome")
        self.n, self.n_inputs, self.n_outputs = len(batch), batch.n_inputs, batch.n_outputs
        self._batch = batch  # the genomes of the stacked program
        self._program = _stack(batch)
        self._rows = np.arange(self.n)  # rows of the program in use
        self._indices: tuple[int, Array, Array] | None = None  # E, the rows' input/output indices

    def outputs(self, obs: Array) -> Array:
        """Network outputs `(P, E, n_outputs)` float64 for observations `(P, E, n_inputs)`."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.ndim != 3 or obs.shape[0] != self.n or obs.shape[2] != self.n_inputs:
            raise ValueError(
                f"expected observations shaped ({self.n}, E, {self.n_inputs}), got {obs.shape}"
            )
        episodes = obs.shape[1]
        if self._indices is None or self._indices[0] != episodes:
            space = self._program.workspace(episodes)
            self._indices = (episodes, space.inputs[self._rows], space.outputs[self._rows])
        _, inputs, outputs = self._indices
        return self._program.run(obs, self._rows, inputs, outputs)

    def subset(self, rows: Array) -> "NEATNetworks":
        """The networks of the given rows.

        The subset keeps evaluating the stacked program (rows do not depend on what else is
        stacked) until it uses half of its rows or fewer; then it stacks its genomes anew.
        """
        used = self._rows[np.asarray(rows, dtype=np.int64).reshape(-1)]
        if 2 * len(used) <= self._program.n:
            return NEATNetworks(self._batch.take(used))
        view = object.__new__(NEATNetworks)
        view.n, view.n_inputs, view.n_outputs = len(used), self.n_inputs, self.n_outputs
        view._batch, view._program, view._rows, view._indices = (
            self._batch,
            self._program,
            used,
            None,
        )
        return view


def _all_finite(z: Array) -> Array:
    """`np.isfinite(z).all(axis=-1)`, one output at a time: numpy reduces a short axis slowly."""
    finite = np.isfinite(z)
    every = finite[..., 0]
    for j in range(1, z.shape[-1]):
        every = every & finite[..., j]
    return every


class NEATActor:
    """Stacked NEAT networks acting in lockstep on `(P, E, n_inputs)` observations."""

    def __init__(
        self,
        networks: NEATNetworks,
        head: ActionHead,
        ids: Array | None = None,
        sample_key: int | None = None,
    ) -> None:
        """Wrap the networks.

        Args:
            networks: the stacked compiled genomes.
            head: turns outputs into actions; its `n_outputs` must match the networks'.
            ids: the individuals' indices in their population (they address the sampling noise).
            sample_key: set for stochastic actions, None for greedy ones.

        """
        if head.n_outputs != networks.n_outputs:
            raise ValueError(
                f"the action head takes {head.n_outputs} outputs, the networks give "
                f"{networks.n_outputs}"
            )
        self.networks, self.head, self.sample_key = networks, head, sample_key
        self.n = networks.n
        self.ids = np.arange(self.n) if ids is None else np.asarray(ids)

    def act(self, obs: Array, step: int) -> tuple[Array, Array]:
        """Actions for every (individual, episode) and whether each output was finite.

        Returns:
            actions: `(P, E)` integers or `(P, E, k)` floats.
            finite: `(P, E)` booleans, False where the network produced NaN or inf.

        """
        z = self.networks.outputs(obs)
        finite = _all_finite(z)
        if self.sample_key is None:
            return self.head.greedy(z), finite
        counters = (
            self.ids[:, None],
            np.arange(obs.shape[1])[None, :],
            np.full((1, 1), step, dtype=np.int64),
        )
        return self.head.sample(z, self.sample_key, counters), finite

    def subset(self, rows: Array) -> "NEATActor":
        """The actor restricted to the given rows (done only when an individual finishes)."""
        return NEATActor(self.networks.subset(rows), self.head, self.ids[rows], self.sample_key)
