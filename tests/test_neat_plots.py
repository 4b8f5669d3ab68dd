"""NEAT figures: the stack plot is species.csv, the drawing is the compiled champion, CLI and errors."""

import csv
import io
import os
import shutil

import numpy as np
import pytest
from helpers import config_from_flags, one_line_error, run_cli, signed
from matplotlib.colors import to_hex

import evolve
from evolve import cli
from evolve.algorithms.neat import plots as neat_plots
from evolve.algorithms.neat.functions import ACTIVATION_NAMES, AGGREGATION_NAMES
from evolve.algorithms.neat.genome import CompiledGenome
from evolve.core import store
from evolve.errors import UsageError

FORMATS = {".png": b"\x89PNG", ".svg": b"<?xml", ".pdf": b"%PDF"}


@pytest.fixture(scope="module")
def cwd(tmp_path_factory):
    """A directory holding a small NEAT run `n` (several species, a hidden node) and a GA run `g`."""
    cwd = tmp_path_factory.mktemp("neat-plots")
    config = config_from_flags(
        "--algo",
        "neat",
        "--generations",
        "4",
        "--pop-size",
        "20",
        "--episodes",
        "2",
        "--target",
        "inf",
        "--set",
        "run.eval_episodes=3",
        "--set",
        "neat.compatibility_threshold=1.5",
        "--set",
        "neat.node_add_prob=0.7",
    )
    evolve.run(config, name="n", directory=cwd / "populations")
    ga = ["run", "--generations", "1", "--pop-size", "4", "--episodes", "1", "--target", "inf"]
    dirs = ["--backend", "serial", "--dir", str(cwd / "populations"), "--name", "g", "--quiet"]
    assert cli.main([*ga, *dirs]) == 0
    return cwd


def read_species_csv(path):
    with open(path, newline="") as f:
        return [tuple(int(cell) for cell in row) for row in list(csv.reader(f))[1:]]


def fake_run(cwd, tmp_path, species=None, genome=None):
    """A NEAT run directory with the real run's config and the given species file or champion."""
    run_dir = tmp_path / "populations" / "fake"
    run_dir.mkdir(parents=True)
    shutil.copy(cwd / "populations" / "n" / "config.toml", run_dir)
    if species is not None:
        (run_dir / "species.csv").write_text(species)
    if genome is not None:
        store.save_champion(run_dir, genome.to_arrays(), {"generation": 7, "fitness": 12.5})
    return run_dir


def bands(fig):
    return {c.get_gid(): c for c in fig.axes[0].collections if str(c.get_gid()).startswith("sp")}


def test_the_stack_plot_is_species_csv(cwd):
    run_dir = cwd / "populations" / "n"
    rows = read_species_csv(run_dir / "species.csv")
    gens = sorted({g for g, _, _ in rows})
    keys = sorted({k for _, k, _ in rows})
    assert len(gens) == 4 and len(keys) >= 2  # a stack worth the name
    sizes = np.zeros((len(keys), len(gens)))
    for g, k, n in rows:
        sizes[keys.index(k), gens.index(g)] = n
    tops = np.cumsum(sizes, axis=0)
    fig = neat_plots.species_figure(run_dir)
    drawn = bands(fig)
    assert list(drawn) == [f"species:{k}" for k in keys]  # one band per species, oldest first
    for i, key in enumerate(keys):
        vertices = drawn[f"species:{key}"].get_paths()[0].vertices
        for j, g in enumerate(gens):
            at = vertices[np.isclose(vertices[:, 0], g), 1]
            assert at.min() == (tops[i - 1, j] if i else 0) and at.max() == tops[i, j]
    ax = fig.axes[0]
    assert ax.get_xlabel() == "generation" and ax.get_ylabel() == "members (genomes)"
    assert fig._suptitle.get_text() == "CartPole-v1 · neat · seed 0"
    assert f"run n: 4 generations, {len(keys)} species in all" in ax.get_title()
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == [f"species {k}" for k in reversed(keys)]  # the stack's order, top first


def test_many_species_have_distinct_colours_and_no_legend(cwd, tmp_path):
    lines = [f"{g},{k},{1 + (g + k) % 3}" for g in range(3) for k in range(1, 13) if k <= 4 * g + 4]
    run_dir = fake_run(cwd, tmp_path, "generation,species,size\n" + "\n".join(lines) + "\n")
    fig = neat_plots.species_figure(run_dir)
    drawn = bands(fig)
    assert len(drawn) == 12 and fig.axes[0].get_legend() is None
    assert len({to_hex(c.get_facecolor()[0]) for c in drawn.values()}) == 12
    early = drawn["species:12"].get_paths()[0].vertices
    assert np.ptp(early[np.isclose(early[:, 0], 0), 1]) == 0  # no members before it appeared


def test_one_generation_is_stacked_bars(cwd, tmp_path):
    run_dir = fake_run(cwd, tmp_path, "generation,species,size\n0,1,11\n0,2,3\n0,4,6\n")
    ax = neat_plots.species_figure(run_dir).axes[0]
    bars = [(p.get_y(), p.get_height(), p.get_gid()) for p in ax.patches]
    assert bars == [(0, 11, "species:1"), (11, 3, "species:2"), (14, 6, "species:4")]
    assert ax.get_xlim() == (-0.5, 0.5)


@pytest.mark.parametrize(
    "text, expected",
    [
        (None, "species.csv: missing (no generation has ended yet)"),
        ("", "species.csv: empty (no generation has ended yet)"),
        ("generation,species,size\n", "species.csv: no generations recorded yet"),
        ("generation,species,size\n0,1,2", "species.csv: no generations recorded yet"),
        ("generation,key\n0,1\n", "species.csv: not a species file"),
        ("generation,species,size\n0,1,2\n1,x,2\n", "species.csv, line 3: '1,x,2': not 3 integers"),
    ],
)
def test_bad_species_files_are_usage_errors(cwd, tmp_path, text, expected):
    run_dir = fake_run(cwd, tmp_path, text)
    with pytest.raises(UsageError, match=expected.replace("(", r"\(").replace(")", r"\)")):
        neat_plots.species_figure(run_dir)


@pytest.mark.parametrize(
    "plant", [os.mkfifo, lambda p: os.symlink("/dev/zero", p)], ids=["fifo", "zero"]
)
def test_a_species_file_that_is_not_a_regular_file_is_refused_at_once(cwd, tmp_path, plant):
    run_dir = fake_run(cwd, tmp_path)
    plant(run_dir / "species.csv")
    with pytest.raises(UsageError, match="species.csv: is"):
        neat_plots.read_species(run_dir)


def test_a_half_written_last_line_is_left_out(cwd, tmp_path):
    run_dir = fake_run(cwd, tmp_path, "generation,species,size\n0,1,5\n1,1,5\n2,1")
    assert list(neat_plots.read_species(run_dir).generations) == [0, 1]


def node_positions(ax):
    return {text.get_text(): text.xy for text in ax.texts}


def test_the_network_is_the_compiled_champion(cwd):
    run_dir = cwd / "populations" / "n"
    genome = CompiledGenome.from_arrays(store.load_champion(run_dir)[0])
    fig = neat_plots.network_figure(run_dir)
    ax = fig.axes[0]
    first = 2 + genome.n_inputs
    expected = [
        f"link:{src}->{first + j}"
        for j in range(len(genome.node_key))
        for src in genome.link_src[genome.link_ptr[j] : genome.link_ptr[j + 1]]
    ]
    assert sorted(line.get_gid() for line in ax.lines) == sorted(expected)
    assert len(ax.lines) == len(genome.link_weight)
    markers = {c.get_gid(): len(c.get_offsets()) for c in ax.collections}
    n_hidden = len(genome.node_key) - genome.n_outputs
    assert markers == {"inputs": 4, "outputs": 2} | ({"hidden": n_hidden} if n_hidden else {})
    assert len(ax.texts) == genome.n_inputs + len(genome.node_key)
    labels = [t.get_text() for t in ax.texts]
    assert labels[:4] == ["obs[0]", "obs[1]", "obs[2]", "obs[3]"]
    assert all(ACTIVATION_NAMES[a] in " ".join(labels) for a in genome.activation)
    assert "only the links that compiled" in ax.get_title()
    assert fig._suptitle.get_text() == "CartPole-v1 · neat · seed 0: champion network"


def test_layers_colours_widths_and_an_output_never_evaluated(cwd, tmp_path):
    # Columns: 0, 1 constants; 2-5 inputs; 6 node 10 (layer 0), 7 node 11 (layer 0),
    # 8 node 12 (layer 1), 9 output 0 (layer 2). Output 1 is never evaluated (column 0).
    act = {name: ACTIVATION_NAMES.index(name) for name in ("relu", "sigmoid", "tanh")}
    genome = CompiledGenome(
        n_inputs=4,
        node_key=np.array([10, 11, 12, 0]),
        layer=np.array([0, 0, 1, 2]),
        activation=np.array([act["relu"], act["sigmoid"], act["tanh"], act["tanh"]]),
        aggregation=np.array([1, 1, AGGREGATION_NAMES.index("max"), 1]),
        bias=np.zeros(4),
        response=np.ones(4),
        link_ptr=np.array([0, 1, 2, 4, 7]),
        link_src=np.array([2, 5, 6, 7, 8, 3, 6]),
        link_weight=np.array([0.5, -1.0, 2.0, -0.25, 1.5, -3.0, 0.0]),
        output_col=np.array([9, 0]),
    )
    fig = neat_plots.network_figure(fake_run(cwd, tmp_path, genome=genome))
    ax = fig.axes[0]
    at = node_positions(ax)
    assert {at[f"obs[{i}]"][0] for i in range(4)} == {0.0}
    assert at["relu\nnode 10"][0] == at["sigmoid\nnode 11"][0] == 1.0
    assert at["tanh (max)\nnode 12"][0] == 2.0
    assert at["out 0: tanh"][0] == at["out 1: not connected (0)"][0] == 3.0
    assert len(ax.texts) == 4 + 4 + 1
    lines = {line.get_gid(): line for line in ax.lines}
    assert sorted(lines) == sorted(
        ["link:2->6", "link:5->7", "link:6->8", "link:7->8", "link:8->9", "link:3->9", "link:6->9"]
    )
    ends = {
        "link:3->9": ("obs[1]", "out 0: tanh"),
        "link:7->8": ("sigmoid\nnode 11", "tanh (max)\nnode 12"),
    }
    for gid, (src, dst) in ends.items():
        xs, ys = lines[gid].get_xdata(), lines[gid].get_ydata()
        assert (xs[0], ys[0]) == tuple(at[src]) and (xs[-1], ys[-1]) == tuple(at[dst])
    colours = {gid: to_hex(line.get_color()) for gid, line in lines.items()}
    assert colours["link:2->6"] == colours["link:6->9"] == to_hex(neat_plots.POSITIVE)
    assert colours["link:5->7"] == colours["link:3->9"] == to_hex(neat_plots.NEGATIVE)
    by_size = sorted(lines, key=lambda gid: lines[gid].get_linewidth())
    assert by_size == [
        "link:6->9",
        "link:7->8",
        "link:2->6",
        "link:5->7",
        "link:8->9",
        "link:6->8",
        "link:3->9",
    ]
    assert "3 hidden nodes, 7 links" in ax.get_title()
    assert "champion of generation 7 (training fitness 12.50)" in ax.get_title()


def test_network_errors(cwd, tmp_path):
    with pytest.raises(UsageError, match="run g is a ga run: its champion is an MLP parameter"):
        neat_plots.network_figure(cwd / "populations" / "g")
    with pytest.raises(UsageError, match="run fake has no champion yet"):
        neat_plots.network_figure(fake_run(cwd, tmp_path))


def test_cli_writes_each_format(cwd, monkeypatch, capsys):
    monkeypatch.chdir(cwd)
    for what in ("species", "network"):
        assert cli.main(["plot", "n", f"--{what}"]) == 0
        assert capsys.readouterr().out == f"wrote plots/n-{what}.png\n"
        assert (cwd / "plots" / f"n-{what}.png").read_bytes().startswith(FORMATS[".png"])
        for suffix, magic in FORMATS.items():
            out = cwd / "out" / f"{what}{suffix}"
            assert cli.main(["plot", "n", f"--{what}", "--out", str(out)]) == 0
            assert capsys.readouterr().out == f"wrote {out}\n"
            assert out.read_bytes().startswith(magic)


def test_cli_misuse_is_one_line_and_exit_2(cwd, monkeypatch, capsys):
    expected = "run g is a ga run: --species draws neat runs only"
    assert expected in one_line_error(run_cli("plot", "g", "--species", cwd=cwd))
    expected = "--species plots one run, not 2: n g"
    assert expected in one_line_error(run_cli("plot", "n", "g", "--species", cwd=cwd))
    monkeypatch.chdir(cwd)
    cases = [
        (["--network", "--aggregate"], "--network draws one neat run; --aggregate is for fitness"),
        (["--species", "--x", "seconds"], "--species draws one neat run; --x is for fitness"),
        (["--species", "--out", "a.gif"], "--out a.gif: unknown format '.gif'"),
    ]
    for flags, message in cases:
        assert cli.main(["plot", "n", *flags]) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, err
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["plot", "n", "--species", "--network"])
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.strip() == (
        "evolve plot: error: argument --network: not allowed with argument --species"
    )
    assert not (cwd / "plots" / "n+g-species.png").exists()


def test_a_champion_whose_arrays_are_not_its_layout_is_a_usage_error(cwd, tmp_path):
    run_dir = tmp_path / "n"
    shutil.copytree(cwd / "populations" / "n", run_dir)
    path = run_dir / "champion.evolve"
    arrays, header = store.load(path, "champion")
    header.pop("sha256", None)
    buffer = io.BytesIO()
    np.savez(buffer, **{**arrays, "n_inputs": np.array([4, 4])})  # a scalar of the layout
    path.write_bytes(signed(header, buffer.getvalue()))
    with pytest.raises(UsageError, match="champion.evolve: "):
        evolve.evaluate(run_dir, episodes=1)
