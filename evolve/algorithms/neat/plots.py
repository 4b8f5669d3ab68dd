"""NEAT figures: species sizes per generation, and a drawing of the champion's network.

`species_figure` stacks the members of each species per generation, from the run's `species.csv`
(read with the csv module; a last line still being written is left out). `network_figure` draws
the champion (`champion.evolve`, read without unpickling) with matplotlib alone, no graphviz:
inputs on the left, hidden nodes in columns by layer, outputs on the right, links coloured by the
sign of their weight and as wide as its magnitude. Only the links that compiled are drawn: enabled
ones on a path to an output, the network `neat.nn.FeedForwardNetwork` evaluates.

Both figures are sized and styled as every evolve figure is (`evolve.style`), and saved so too:

>>> from evolve import style  # doctest: +SKIP
>>> from evolve.algorithms.neat import plots  # doctest: +SKIP
>>> style.save(plots.species_figure("populations/n"), "plots/n-species.png")  # doctest: +SKIP
"""

import csv
import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import patheffects, rc_context
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from evolve import config, safe_files
from evolve.algorithms.neat.algorithm import SPECIES_COLUMNS, SPECIES_FILE
from evolve.algorithms.neat.functions import ACTIVATION_NAMES, AGGREGATION_NAMES
from evolve.algorithms.neat.genome import CompiledGenome
from evolve.config import Config
from evolve.core import rundir, store
from evolve.core.history import MAX_BYTES as CSV_MAX_BYTES
from evolve.core.results import Run
from evolve.errors import UsageError
from evolve.runtime.neat import CONSTANT_COLUMNS
from evolve.style import LEGEND, PALETTE, SIZE, STYLE, colours, new_figure

LEGEND_MAX = len(PALETTE)
"""Species get a legend entry (and a palette colour) up to this many; past it, viridis, no legend."""

POSITIVE, NEGATIVE = PALETTE[0], PALETTE[1]  # link colours: blue for w >= 0, orange for w < 0
INPUT, HIDDEN, OUTPUT = "#BBBBBB", "#FFFFFF", "#333333"  # node faces


@dataclass(frozen=True)
class SpeciesHistory:
    """Members of each species per generation, as `species.csv` records them.

    Attributes:
        generations: `(G,)` the generations recorded, ascending.
        species: `(S,)` species keys, ascending (neat-python numbers species as they appear).
        sizes: `(S, G)` members of each species in each generation (0 where it had none).

    """

    generations: np.ndarray
    species: np.ndarray
    sizes: np.ndarray


def _run_dir(run: "str | os.PathLike[str] | Run") -> tuple[Path, Config]:
    path = Path(run.path if isinstance(run, Run) else run)
    run_dir = rundir.find(path.parent, path.name)
    return run_dir, config.load_file(run_dir / rundir.CONFIG_FILE)


def _title(cfg: Config) -> str:
    return f"{cfg.env.id} · {cfg.run.algorithm} · seed {cfg.run.seed}"


def read_species(run_dir: Path, algorithm: str = "neat") -> SpeciesHistory:
    """Parse `run_dir/species.csv`; `UsageError` for a missing, empty or malformed file."""
    path = run_dir / SPECIES_FILE
    try:
        text = safe_files.read_bytes(path, CSV_MAX_BYTES).decode()
    except safe_files.UnsafeFile as exc:
        if not exc.missing:
            raise
        if algorithm != "neat":
            raise UsageError(
                f"run {run_dir.name} is a {algorithm} run: only NEAT runs have species "
                f"({path} missing)"
            ) from exc
        raise UsageError(f"{path}: missing (no generation has ended yet)") from exc
    except UnicodeDecodeError as exc:
        raise UsageError(f"{path}: cannot read: {exc}") from exc
    complete = text[: text.rfind("\n") + 1]  # a last line without its newline is being written
    reader = csv.reader(io.StringIO(complete, newline=""))
    header = next(reader, None)
    if header is None:
        raise UsageError(f"{path}: empty (no generation has ended yet)")
    if tuple(header) != SPECIES_COLUMNS:
        raise UsageError(f"{path}: not a species file (header {','.join(header)!r})")
    rows: list[tuple[int, int, int]] = []
    for line, cells in enumerate(reader, start=2):
        try:
            generation, key, size = (int(cell) for cell in cells)
        except ValueError as exc:
            raise UsageError(f"{path}, line {line}: {','.join(cells)!r}: not 3 integers") from exc
        rows.append((generation, key, size))
    if not rows:
        raise UsageError(f"{path}: no generations recorded yet")
    table = np.array(rows, dtype=np.int64)
    generations, g_index = np.unique(table[:, 0], return_inverse=True)
    species, s_index = np.unique(table[:, 1], return_inverse=True)
    sizes = np.zeros((len(species), len(generations)), dtype=np.int64)
    np.add.at(sizes, (s_index, g_index), table[:, 2])
    return SpeciesHistory(generations, species, sizes)


def species_figure(run: "str | os.PathLike[str] | Run") -> Figure:
    """A stack plot of the members of each species per generation.

    Args:
        run: a run directory (e.g. `populations/NAME`) or an `evolve.Run`.

    Returns:
        The figure, sized for a slide. Species are stacked oldest at the bottom; the band of species
        K is a `PolyCollection` with gid `species:K` (a bar container, for a single generation).

    Raises:
        UsageError: no such run, not a NEAT run, no generation recorded yet, a malformed file.

    """
    run_dir, cfg = _run_dir(run)
    history = read_species(run_dir, cfg.run.algorithm)
    gens, keys, sizes = history.generations, history.species, history.sizes
    fills = colours(len(keys))
    labels = [f"species {key}" for key in keys]
    with rc_context(STYLE):
        fig, ax = new_figure()
        style: dict[str, Any] = {"edgecolor": "white", "linewidth": 0.6}
        if len(gens) == 1:  # an area over one generation has no width: stacked bars instead
            bottom = 0
            for size, colour, label, key in zip(sizes[:, 0], fills, labels, keys, strict=True):
                ax.bar(gens, [size], 0.6, bottom, color=colour, label=label, gid=f"species:{key}")
                bottom += size
            ax.set_xlim(gens[0] - 0.5, gens[0] + 0.5)
        else:
            bands = ax.stackplot(gens, sizes, colors=fills, labels=labels, **style)
            for band, key in zip(bands, keys, strict=True):
                band.set_gid(f"species:{key}")
            ax.margins(x=0)
        if len(keys) <= LEGEND_MAX:
            handles, texts = ax.get_legend_handles_labels()
            ax.legend(handles[::-1], texts[::-1], **LEGEND)  # in the stack's order, top first
        alive = int(np.count_nonzero(sizes[:, -1]))
        n = len(gens)
        fig.suptitle(_title(cfg), fontweight="bold")
        ax.set_title(
            f"members of each species per generation (oldest species at the bottom)\n"
            f"run {run_dir.name}: {n} generation{'s' * (n > 1)}, {len(keys)} species in all, "
            f"{alive} alive in generation {gens[-1]}",
            color="#444444",
        )
        ax.set_xlabel("generation")
        ax.set_ylabel("members (genomes)")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True, min_n_ticks=1))
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_ylim(0, max(1, int(sizes.sum(axis=0).max())) * 1.04)
        ax.grid(axis="x", visible=False)
        ax.set_axisbelow(False)  # the grid over the bands, where it helps read the stack
    return fig


def champion_genome(
    run_dir: Path, algorithm: str = "neat"
) -> tuple[CompiledGenome, dict[str, Any]]:
    """The run's champion as a compiled genome, with its metadata.

    Raises:
        UsageError: no champion yet, a champion that is not a compiled genome (not a NEAT run), or
            a corrupt champion file.

    """
    arrays, meta = store.load_champion(run_dir)
    path = run_dir / rundir.CHAMPION_FILE
    if "node_key" not in arrays:
        what = "an MLP parameter vector" if "params" in arrays else "not a compiled genome"
        raise UsageError(
            f"run {run_dir.name} is a {meta.get('algorithm', algorithm)} run: its champion is "
            f"{what}, not a NEAT network ({path})"
        )
    try:
        return CompiledGenome.from_arrays(arrays), meta
    except ValueError as exc:
        raise store.CorruptFile(f"{path}: {exc}") from exc


XLIM_MARGIN, YLIM = 0.75, (-1.2, 1.15)  # data units around the columns (1 apart) and rows
AXES_POINTS = (0.85 * SIZE[0] * 72, 0.70 * SIZE[1] * 72)  # about what the layout leaves the axes
ROW_STEP = 2 / 3  # the widest spacing of a column's nodes, in data units (4 rows fill the height)


@dataclass(frozen=True)
class _Node:
    """A node where it is drawn; sizes in points shrink when its column is crowded."""

    column: int  # value column in the compiled genome (`CONSTANT_COLUMNS + i` for input i)
    x: float
    y: float
    label: str
    kind: str  # "input", "hidden" or "output"
    spacing: float  # points between the node and the next one of its column

    @property
    def diameter(self) -> float:
        return min(16.0, 0.8 * self.spacing)

    @property
    def font(self) -> float:
        return max(5.0, min(9.5 if self.kind == "hidden" else 11.0, 0.8 * self.spacing))

    @property
    def beside(self) -> bool:
        """A hidden node's label goes to its right, on one line, where there is no room below."""
        return self.kind == "hidden" and self.spacing < 3.6 * self.font + self.diameter

    def text(self) -> str:
        return self.label.replace("\n", " · ") if self.beside else self.label

    def label_offset(self) -> tuple[tuple[float, float], str, str]:
        """Where the label goes, in points from the node: offset, horizontal, vertical alignment."""
        gap = self.diameter / 2 + 4
        if self.kind == "input":
            return (-gap, 0.0), "right", "center"
        if self.kind == "output" or self.beside:
            return (gap, 0.0), "left", "center"
        return (0.0, -gap + 1), "center", "top"

    def obstacles(self) -> list[tuple[float, float, float]]:
        """What links keep clear of: (dx, dy, radius) in points from the node's centre."""
        found = [(0.0, 0.0, self.diameter / 2 + 5)]
        if self.kind != "hidden":
            return found
        (dx, dy), _, _ = self.label_offset()
        f = self.font
        if self.beside:
            width = 0.55 * f * len(self.text())
            return found + [(dx + u, 0.0, 0.7 * f) for u in np.arange(0.5 * f, width, f)]
        return found + [(u, dy - 1.1 * f, 1.2 * f) for u in (-1.5 * f, 0.0, 1.5 * f)]


def _spread(n: int) -> tuple[np.ndarray, float]:
    """Heights of a column of n nodes, top to bottom, centred on 0, and their spacing."""
    step = min(ROW_STEP, (YLIM[1] - YLIM[0] - 0.45) / max(n - 1, 1))
    return (np.arange(n)[::-1] - (n - 1) / 2) * step, step


def _layout(genome: CompiledGenome) -> list[_Node]:
    """Inputs at x = 0, hidden layers at x = 1, 2, ..., outputs in the last column.

    Hidden nodes of a column are ordered by the mean height of the nodes they read, so that links
    cross less.
    """
    points_per_unit = AXES_POINTS[1] / (YLIM[1] - YLIM[0])
    first = CONSTANT_COLUMNS + genome.n_inputs
    outputs = {int(col) for col in genome.output_col if col >= first}
    hidden = [j for j in range(len(genome.node_key)) if first + j not in outputs]
    layers = sorted({int(genome.layer[j]) for j in hidden})
    columns = [[j for j in hidden if genome.layer[j] == layer] for layer in layers]

    def activation(j: int) -> str:
        name = ACTIVATION_NAMES[genome.activation[j]]
        aggregation = AGGREGATION_NAMES[genome.aggregation[j]]
        return name if aggregation == "sum" else f"{name} ({aggregation})"

    def source_height(j: int) -> float:
        srcs = genome.link_src[genome.link_ptr[j] : genome.link_ptr[j + 1]]
        known = [heights[int(s)] for s in srcs if int(s) in heights]
        return float(np.mean(known)) if known else 0.0

    heights: dict[int, float] = {}
    nodes = []
    ys, step = _spread(genome.n_inputs)
    for i, y in enumerate(ys):
        heights[CONSTANT_COLUMNS + i] = float(y)
        nodes.append(
            _Node(CONSTANT_COLUMNS + i, 0.0, float(y), f"obs[{i}]", "input", step * points_per_unit)
        )
    for x, column in enumerate(columns, start=1):
        ordered = sorted(column, key=lambda j: (-source_height(j), int(genome.node_key[j])))
        ys, step = _spread(len(ordered))
        for j, y in zip(ordered, ys, strict=True):
            heights[first + j] = float(y)
            label = f"{activation(j)}\nnode {genome.node_key[j]}"
            nodes.append(
                _Node(first + j, float(x), float(y), label, "hidden", step * points_per_unit)
            )
    ys, step = _spread(genome.n_outputs)
    for j, (col, y) in enumerate(zip(genome.output_col.tolist(), ys, strict=True)):
        evaluated = col >= first
        label = f"out {j}: " + (activation(col - first) if evaluated else "not connected (0)")
        # An output that is never evaluated reads the constant 0: a node of its own, no links.
        nodes.append(
            _Node(
                col if evaluated else -1 - j,
                len(columns) + 1.0,
                float(y),
                label,
                "output",
                step * points_per_unit,
            )
        )
    return nodes


def _clear_path(
    a: _Node, b: _Node, nodes: list[_Node], scale: tuple[float, float], width: float
) -> np.ndarray:
    """Points of the link a -> b: straight, or bowed just enough to pass clear of other nodes.

    `scale` converts data units to (roughly) points along x and y, so that "clear" means a node's
    radius (or a hidden node's label), half the link's `width` and a margin on the page, whatever
    the numbers of columns and rows.
    """
    sx, sy = scale
    others = np.array(
        [
            (n.x * sx + dx, n.y * sy + dy, radius)
            for n in nodes
            if n is not a and n is not b
            for dx, dy, radius in n.obstacles()
        ]
    ).reshape(-1, 3)
    t = np.linspace(0.0, 1.0, 201)[:, None]  # samples a few points apart on the page
    start, end = np.array([a.x, a.y]), np.array([b.x, b.y])
    middle = (start + end) / 2
    outward = 1.0 if middle[1] >= 0 else -1.0  # bow away from the middle row first
    best, best_gap = np.stack([start, end]), -np.inf
    for bow in (0.0, 0.2, -0.2, 0.4, -0.4, 0.6, -0.6, 0.9, -0.9, 1.2, -1.2):
        control = middle + np.array([0.0, outward * bow])
        points = (1 - t) ** 2 * start + 2 * (1 - t) * t * control + t**2 * end
        if points[:, 1].max() > YLIM[1] - 0.05 or points[:, 1].min() < YLIM[0] + 0.05:
            continue  # it would leave the axes (and be cut off)
        scaled = points * np.array([sx, sy])
        distance = np.sqrt(((scaled[:, None, :] - others[None, :, :2]) ** 2).sum(-1))
        gap = float((distance - others[:, 2]).min(initial=np.inf)) - width / 2
        if gap > best_gap:
            best, best_gap = (points if bow else points[[0, -1]]), gap
        if gap > 0:
            break
    return best  # when crowded, the path that passes farthest from every node


def _column_names(last: int) -> list[str]:
    hidden = [f"hidden\nlayer {x}" for x in range(1, last)]
    return ["inputs\n(observation)", *hidden, "outputs\n(network)"]


def network_figure(run: "str | os.PathLike[str] | Run") -> Figure:
    """A drawing of the run's champion network.

    Args:
        run: a run directory (e.g. `populations/NAME`) or an `evolve.Run`.

    Returns:
        The figure, sized for a slide. Each link that compiled is one `Line2D` with gid
        `link:SRC->DST` (value columns of the compiled genome), blue for a weight >= 0, orange
        below, its width growing with |weight|, bowed where a straight line would cross a node;
        nodes are scatter points with gids `inputs`, `hidden` and `outputs`, each with one text
        label (the observation index, or the activation and node key).

    Raises:
        UsageError: no such run, no champion yet, a champion that is not a NEAT network.

    """
    run_dir, cfg = _run_dir(run)
    genome, meta = champion_genome(run_dir, cfg.run.algorithm)
    nodes = _layout(genome)
    where = {node.column: node for node in nodes}
    first = CONSTANT_COLUMNS + genome.n_inputs
    weights = genome.link_weight
    biggest = float(np.abs(weights).max()) if len(weights) else 1.0
    biggest = biggest if biggest > 0 else 1.0
    last = int(max(node.x for node in nodes))
    xlim = (-XLIM_MARGIN, last + XLIM_MARGIN)
    scale = (AXES_POINTS[0] / (xlim[1] - xlim[0]), AXES_POINTS[1] / (YLIM[1] - YLIM[0]))
    with rc_context(STYLE):
        fig, ax = new_figure()
        for j in range(len(genome.node_key)):
            dst = where[first + j]
            for k in range(genome.link_ptr[j], genome.link_ptr[j + 1]):
                src, w = where[int(genome.link_src[k])], float(weights[k])
                width = 0.5 + 4.5 * abs(w) / biggest
                points = _clear_path(src, dst, nodes, scale, width)
                ax.plot(
                    points[:, 0],
                    points[:, 1],
                    color=POSITIVE if w >= 0 else NEGATIVE,
                    linewidth=width,
                    alpha=0.8,
                    solid_capstyle="round",
                    zorder=1,
                    gid=f"link:{src.column}->{dst.column}",
                )
        faces = {"input": INPUT, "hidden": HIDDEN, "output": OUTPUT}
        for kind, gid in (("input", "inputs"), ("hidden", "hidden"), ("output", "outputs")):
            group = [node for node in nodes if node.kind == kind]
            if group:
                ax.scatter(
                    [node.x for node in group],
                    [node.y for node in group],
                    s=[node.diameter**2 for node in group],
                    c=faces[kind],
                    edgecolors="black",
                    linewidths=[min(1.2, node.diameter / 12) for node in group],
                    zorder=3,
                    gid=gid,
                )
        for node in nodes:
            offset, ha, va = node.label_offset()
            ax.annotate(
                node.text(),
                (node.x, node.y),
                xytext=offset,
                textcoords="offset points",
                ha=ha,
                va=va,
                fontsize=node.font,
                linespacing=1.0,
                path_effects=[patheffects.withStroke(linewidth=3, foreground="white")],
                zorder=4,
            )
        ax.set_xlim(*xlim)
        ax.set_ylim(*YLIM)
        ax.set_yticks([])
        ax.xaxis.tick_top()
        ax.set_xticks(np.arange(last + 1), _column_names(last))
        ax.tick_params(axis="x", length=0, labelsize=11, labelcolor="#444444")
        ax.grid(False)
        for spine in ax.spines.values():
            spine.set_visible(False)
        _network_legend(fig, biggest)
        fig.suptitle(f"{_title(cfg)}: champion network", fontweight="bold")
        generation, fitness = meta.get("generation"), meta.get("fitness")
        found = "" if generation is None else f" of generation {generation}"
        score = "" if fitness is None else f" (training fitness {fitness:.2f})"
        n_hidden, n_links = sum(node.kind == "hidden" for node in nodes), len(weights)
        ax.set_title(
            f"run {run_dir.name}: champion{found}{score}, {n_hidden} hidden "
            f"node{'s' * (n_hidden != 1)}, {n_links} link{'s' * (n_links != 1)}\n"
            "drawn: only the links that compiled (enabled, on a path to an output)",
            color="#444444",
        )
    return fig


def _network_legend(fig: Figure, biggest: float) -> None:
    def node(face: str) -> Line2D:
        return Line2D([], [], marker="o", color="black", markerfacecolor=face, ls="", ms=11)

    entries: list[tuple[Any, str]] = [
        (Line2D([], [], color=POSITIVE, linewidth=3), "weight ≥ 0"),
        (Line2D([], [], color=NEGATIVE, linewidth=3), "weight < 0"),
        (Line2D([], [], color="black", linewidth=0.5), "|weight| ≈ 0"),
        (Line2D([], [], color="black", linewidth=5.0), f"|weight| = {biggest:.3g}"),
        (node(INPUT), "input"),
        (node(HIDDEN), "hidden node"),
        (node(OUTPUT), "output node"),
    ]
    handles, labels = zip(*entries, strict=True)
    fig.legend(handles, labels, loc="outside lower center", ncols=4, frameon=False)


def default_out(name: str, what: str) -> Path:
    """`plots/NAME-species.png` or `plots/NAME-network.png`.

    >>> str(default_out("n", "species"))
    'plots/n-species.png'
    """
    return Path("plots") / f"{name}-{what}.png"
