"""Fitness figures: the plotted data is the history, every x axis, formats, aggregation, bad input."""

import itertools
import math
import os
import signal
import subprocess
import warnings

import numpy as np
import pytest
from helpers import (
    LONG_RUN,
    file_size_limit,
    one_line_error,
    run_cli,
    start_cli,
    wait_for_rows,
)
from matplotlib.colors import to_rgba

from evolve import style
from evolve.core.history import COLUMNS
from evolve.errors import UsageError
from evolve.viz import plotting

HEADER = ",".join(COLUMNS)


def history_rows(n, seed=0, eval_every=3, steps_per_gen=1000):
    """Rows in the history.csv format, with values that depend on the seed."""
    rng = np.random.default_rng(seed)
    rows = []
    for g in range(n):
        best = float(min(500.0, 20.0 + 40.0 * g + rng.integers(0, 30)))
        mean = best / 2 + float(rng.random())
        measured = g % eval_every == eval_every - 1
        rows.append(
            {
                "generation": g,
                "env_steps": (g + 1) * steps_per_gen + seed * 37,
                "evaluations": (g + 1) * 10,
                "seconds": 0.25 * (g + 1) + 0.01 * seed,
                "best": best,
                "mean": mean,
                "median": mean - 1.5,
                "std": 10.0 + g,
                "min": 9.0,
                "failed": 0,
                "eval_return": best - 5.0 if measured else None,
            }
        )
    return rows


def write_run(
    parent, name, rows, seed=0, sigma=0.1, episodes=5, target="475.0", columns=COLUMNS, tail=""
):
    run_dir = parent / name
    run_dir.mkdir(parents=True)
    (run_dir / "config.toml").write_text(
        f'[run]\nalgorithm = "ga"\nseed = {seed}\ntarget = {target}\neval_episodes = 7\n'
        f'[env]\nid = "CartPole-v1"\n[evaluation]\nepisodes = {episodes}\n[ga]\nsigma = {sigma}\n'
    )
    lines = [",".join(columns)]
    for row in rows:
        cells = ["" if row.get(c) is None else repr(row[c]) for c in columns]
        lines.append(",".join(cells))
    (run_dir / "history.csv").write_text("\r\n".join(lines) + "\r\n" + tail)
    return run_dir


def by_gid(fig, gid):
    drawn = [a for ax in fig.axes for a in [*ax.lines, *ax.collections]]
    found = [a for a in drawn if a.get_gid() == gid]
    assert len(found) == 1, (gid, [a.get_gid() for a in drawn])
    return found[0]


def column(rows, name):
    return np.array([math.nan if r[name] is None else float(r[name]) for r in rows])


def band_limits(collection, xs):
    vertices = collection.get_paths()[0].vertices
    low = [vertices[np.isclose(vertices[:, 0], x), 1].min() for x in xs]
    high = [vertices[np.isclose(vertices[:, 0], x), 1].max() for x in xs]
    return np.array(low), np.array(high)


def step_band_limits(collection, xs):
    """A step band's low and high on each step [xs[i], xs[i+1]): its horizontal edges there."""
    v = collection.get_paths()[0].vertices
    flat = [
        (min(a[0], b[0]), max(a[0], b[0]), a[1]) for a, b in itertools.pairwise(v) if a[1] == b[1]
    ]
    mids = (xs[:-1] + xs[1:]) / 2
    edges = [[y for x0, x1, y in flat if x0 < m < x1] for m in mids]
    return np.array([min(e) for e in edges]), np.array([max(e) for e in edges])


def test_single_run_plots_exactly_the_history(tmp_path):
    rows = history_rows(10)
    rows[4]["best"] = 12.0  # a generation worse than the one before: the best so far stays
    run_dir = write_run(tmp_path, "a", rows)
    fig = plotting.figure([run_dir])
    xs = column(rows, "generation")
    for name in ("mean", "median"):
        line = by_gid(fig, f"a:{name}")
        assert np.array_equal(line.get_xdata(), xs)
        assert np.array_equal(line.get_ydata(), column(rows, name))
    best = by_gid(fig, "a:best").get_ydata()
    assert np.array_equal(best, np.maximum.accumulate(column(rows, "best")))
    assert best[4] == best[3] > 12.0
    low, high = band_limits(by_gid(fig, "a:band"), xs)
    assert np.array_equal(low, column(rows, "min")) and np.array_equal(high, column(rows, "best"))
    measured = [r for r in rows if r["eval_return"] is not None]
    points = by_gid(fig, "a:eval_return").get_offsets()
    assert np.array_equal(points[:, 0], column(measured, "generation"))
    assert np.array_equal(points[:, 1], column(measured, "eval_return"))
    assert [tuple(t.get_ydata()) for t in fig.axes[0].lines if t.get_gid() == "target"] == [
        (475.0, 475.0)
    ]
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "best fitness so far" in legend and "target 475 (reward threshold)" in legend
    assert "population, lowest to highest" in legend
    assert "(7 fresh episodes)" in " ".join(legend)
    assert fig._suptitle.get_text() == "CartPole-v1 · ga · seed 0"
    assert "10 generations" in fig.axes[0].get_title()
    assert fig.axes[0].get_ylabel() == "return (fitness: mean of 5 episodes)"


@pytest.mark.parametrize("x", ["generation", "env_steps", "seconds"])
def test_each_x_axis(tmp_path, x):
    rows = history_rows(6)
    run_dir = write_run(tmp_path, "a", rows)
    fig = plotting.figure([run_dir], x=x)
    assert np.array_equal(by_gid(fig, "a:best").get_xdata(), column(rows, x))
    assert np.array_equal(
        by_gid(fig, "a:eval_return").get_offsets()[:, 0], [column(rows, x)[2], column(rows, x)[5]]
    )
    assert fig.axes[0].get_xlabel() == plotting.X_AXES[x]
    with pytest.raises(UsageError, match="x axis 'steps': must be one of"):
        plotting.figure([run_dir], x="steps")


@pytest.mark.parametrize(
    "suffix, magic", [(".png", b"\x89PNG"), (".svg", b"<?xml"), (".pdf", b"%PDF")]
)
def test_each_output_format(tmp_path, suffix, magic):
    run_dir = write_run(tmp_path, "a", history_rows(4))
    out = style.save(plotting.figure([run_dir]), tmp_path / "deep" / f"fig{suffix}")
    assert out.read_bytes().startswith(magic)


def test_png_is_sized_for_a_slide(tmp_path):
    from PIL import Image

    run_dir = write_run(tmp_path, "a", history_rows(4))
    out = style.save(plotting.figure([run_dir]), tmp_path / "fig.png")
    with Image.open(out) as image:
        assert image.size == (1500, 843)


def test_unknown_format_is_refused(tmp_path):
    with pytest.raises(UsageError, match=r"^out='.*fig.jpg': unknown format '.jpg'"):
        style.check_out(tmp_path / "fig.jpg")


def test_overlay_names_env_algorithm_and_seed(tmp_path):
    dirs = [write_run(tmp_path, f"s{s}", history_rows(5 + s, seed=s), seed=s) for s in range(3)]
    fig = plotting.figure(dirs, x="env_steps")
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert [f"CartPole-v1 · ga · seed {s}" for s in range(3)] == legend[:3]
    for s in range(3):
        rows = history_rows(5 + s, seed=s)
        line = by_gid(fig, f"s{s}:best")
        assert np.array_equal(line.get_xdata(), column(rows, "env_steps"))
        assert np.array_equal(line.get_ydata(), column(rows, "best"))
        assert np.array_equal(by_gid(fig, f"s{s}:mean").get_ydata(), column(rows, "mean"))
    assert "3 runs" in fig._suptitle.get_text()


def test_overlay_labels_that_would_clash_name_the_difference(tmp_path):
    a = write_run(tmp_path, "a", history_rows(3), sigma=0.1)
    b = write_run(tmp_path, "b", history_rows(3), sigma=0.05)
    legend = [t.get_text() for t in plotting.figure([a, b]).axes[0].get_legend().get_texts()]
    assert legend[:2] == [
        "CartPole-v1 · ga · seed 0\nsigma=0.1",
        "CartPole-v1 · ga · seed 0\nsigma=0.05",
    ]


def step_values(xs, ys, grid):
    """A seed's latest value at or before each grid point."""
    return np.array([ys[np.flatnonzero(xs <= g)[-1]] for g in grid])


def test_aggregate_is_the_median_and_range_of_seeds_over_the_common_generations(tmp_path):
    lengths = (8, 10, 12)
    dirs = [
        write_run(tmp_path, f"s{s}", history_rows(n, seed=s), seed=s) for s, n in enumerate(lengths)
    ]
    fig = plotting.figure(dirs, aggregate=True)
    rows = [history_rows(n, seed=s)[:8] for s, n in enumerate(lengths)]
    best = np.stack([np.maximum.accumulate(column(r, "best")) for r in rows])
    mean = np.stack([column(r, "mean") for r in rows])
    line = by_gid(fig, "group0:best")
    assert np.array_equal(line.get_xdata(), np.arange(8))  # no seed stopped by its target
    assert np.array_equal(line.get_ydata(), np.median(best, axis=0))
    assert np.array_equal(by_gid(fig, "group0:mean").get_ydata(), np.median(mean, axis=0))
    low, high = band_limits(by_gid(fig, "group0:band"), np.arange(8))
    assert np.array_equal(low, best.min(0)) and np.array_equal(high, best.max(0))
    assert by_gid(fig, "group0:cut").get_xdata() == [7]  # seed 0 stopped short of the target
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend[0] == "CartPole-v1 · ga · seeds 0-2\n(median of 3 runs)"
    assert "lowest to highest seed" in legend
    assert fig.axes[0].get_title() == "up to generation 7, where a run short of the target stopped"


def test_aggregate_bands_stay_within_the_seeds(tmp_path):
    """Every point of the band is some seed's value: never past what a seed reached."""
    dirs = []
    for s in range(4):
        rows = history_rows(9, seed=s)
        for r in rows:
            r["best"] = min(500.0, r["best"] * (1 + s))  # spread, capped at CartPole's 500
        dirs.append(write_run(tmp_path, f"s{s}", rows, seed=s))
    fig = plotting.figure(dirs, x="env_steps", aggregate=True)
    histories = [plotting.read_run(d) for d in dirs]
    xs = by_gid(fig, "group0:best").get_xdata()
    per_seed = np.stack(
        [step_values(h.columns["env_steps"], plotting.best_so_far(h), xs) for h in histories]
    )
    low, high = step_band_limits(by_gid(fig, "group0:band"), xs)
    assert np.array_equal(low, per_seed.min(0)[:-1]) and np.array_equal(high, per_seed.max(0)[:-1])
    assert high.max() <= 500.0
    assert np.array_equal(by_gid(fig, "group0:best").get_ydata(), np.median(per_seed, axis=0))
    assert xs[0] == max(h.columns["env_steps"][0] for h in histories)  # all seeds from here
    assert np.all(np.diff(by_gid(fig, "group0:best").get_ydata()) >= 0)  # best so far: monotone


def test_aggregate_holds_a_seed_that_reached_its_target_and_marks_where(tmp_path):
    short = history_rows(5, seed=0)
    short[-1]["eval_return"] = 480.0  # it reached 475 on held-out episodes, which stopped it
    dirs = [
        write_run(tmp_path, "s0", short, seed=0),
        write_run(tmp_path, "s1", history_rows(9, seed=1), seed=1),
    ]
    fig = plotting.figure(dirs, aggregate=True)
    line = by_gid(fig, "group0:best")
    assert np.array_equal(line.get_xdata(), np.arange(9))  # to the end of the seed still going
    held = np.maximum.accumulate(column(short, "best"))[-1]
    low, high = band_limits(by_gid(fig, "group0:band"), np.arange(5, 9))
    assert held in low or held in high  # the stopped seed still counts, at its last value
    assert by_gid(fig, "group0:stops").get_offsets().tolist() == [[4.0, held]]
    assert fig.axes[0].get_title() == ""
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "a seed reached its target\nand stopped (held after)" in legend


def test_aggregate_groups_runs_that_differ_in_more_than_seed(tmp_path):
    dirs = [
        write_run(tmp_path, "a0", history_rows(4, seed=0), seed=0),
        write_run(tmp_path, "a1", history_rows(4, seed=1), seed=1),
        write_run(tmp_path, "b0", history_rows(4, seed=2), seed=0, sigma=0.3),
    ]
    fig = plotting.figure(dirs, aggregate=True)
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend[:2] == [
        "CartPole-v1 · ga · seeds 0, 1\n(median of 2 runs; sigma=0.1)",
        "CartPole-v1 · ga · seed 0\n(median of 1 run; sigma=0.3)",
    ]
    assert np.array_equal(
        by_gid(fig, "group1:best").get_ydata(),
        np.maximum.accumulate(column(history_rows(4, seed=2), "best")),
    )


def test_run_in_progress_extra_columns_and_a_half_written_line(tmp_path):
    columns = (*COLUMNS, "species")
    rows = [dict(r, species=3) for r in history_rows(3)]
    run_dir = write_run(tmp_path, "a", rows, columns=columns, tail="3,4000,40,1.0,2")
    fig = plotting.figure([run_dir], x="seconds")
    assert np.array_equal(by_gid(fig, "a:best").get_ydata(), column(rows, "best"))
    assert not (run_dir / "champion.evolve").exists()


def test_not_a_number_names_file_line_and_column(tmp_path):
    run_dir = write_run(tmp_path, "a", history_rows(3))
    lines = (run_dir / "history.csv").read_text().splitlines()
    cells = lines[2].split(",")
    cells[COLUMNS.index("best")] = "lots"
    lines[2] = ",".join(cells)
    (run_dir / "history.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(UsageError, match=r"history.csv, line 3: best = 'lots': not a number"):
        plotting.figure([run_dir])


def test_all_failed_generation_leaves_a_gap_and_the_best_so_far_goes_on(tmp_path):
    rows = history_rows(4)
    rows[2].update(best=math.nan, mean=math.nan, median=math.nan, std=math.nan, min=math.nan)
    fig = plotting.figure([write_run(tmp_path, "a", rows)])
    assert np.isnan(by_gid(fig, "a:mean").get_ydata()[2])
    assert by_gid(fig, "a:best").get_ydata()[2] == rows[1]["best"]


def test_aggregate_of_a_generation_every_run_failed_is_a_gap_without_warnings(tmp_path):
    dirs = []
    for seed in range(2):
        rows = history_rows(4, seed=seed)
        rows[2].update(best=math.nan, mean=math.nan, median=math.nan, std=math.nan, failed=10)
        dirs.append(write_run(tmp_path, f"s{seed}", rows, seed=seed))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's "Mean of empty slice" among them
        fig = plotting.figure(dirs, aggregate=True)
    mean = by_gid(fig, "group0:mean").get_ydata()
    assert np.isnan(mean[2]) and not np.isnan(mean[[0, 1, 3]]).any()
    assert not np.isnan(by_gid(fig, "group0:best").get_ydata()).any()


def test_cli_default_output_and_dir(tmp_path):
    write_run(tmp_path / "pops", "a", history_rows(4))
    write_run(tmp_path / "pops", "b", history_rows(4, seed=1), seed=1)
    result = run_cli("plot", "a", "--dir", "pops", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "wrote plots/a.png"
    assert (tmp_path / "plots" / "a.png").read_bytes().startswith(b"\x89PNG")
    result = run_cli(
        "plot",
        "a",
        "b",
        "--dir",
        "pops",
        "--aggregate",
        "--x",
        "seconds",
        "--out",
        "c.svg",
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "c.svg").read_bytes().startswith(b"<?xml")


def test_cli_bad_input_is_one_line_and_exit_2(tmp_path):
    write_run(tmp_path / "populations", "ok", history_rows(3))
    write_run(tmp_path / "populations", "empty", [])
    cases = [
        (["plot", "nope"], "no run 'nope' in populations"),
        (["plot", "empty"], "history.csv: no generations recorded yet"),
        (["plot", "ok", "--x", "steps"], "argument --x: invalid choice: 'steps'"),
        (["plot", "ok", "--out", "a.jpg"], "--out a.jpg: unknown format '.jpg'"),
    ]
    for args, expected in cases:
        assert expected in one_line_error(run_cli(*args, cwd=tmp_path))


def test_plot_of_a_real_run_in_progress(tmp_path):
    proc = start_cli(
        *LONG_RUN,
        "--pop-size",
        "10",
        "--episodes",
        "2",
        "--backend",
        "serial",
        "--name",
        "live",
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
    )
    try:
        wait_for_rows(tmp_path / "populations" / "live", 3, proc)
        fig = plotting.figure([tmp_path / "populations" / "live"], x="env_steps")
        ys = by_gid(fig, "live:best").get_ydata()
        assert len(ys) >= 3
        result = run_cli("plot", "live", cwd=tmp_path)
        assert result.returncode == 0, result.stderr
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=60)


def test_a_run_with_one_generation_is_visible(tmp_path):
    rows = history_rows(1)
    fig = plotting.figure([write_run(tmp_path, "a", rows)])
    assert by_gid(fig, "a:best").get_marker() == "o"
    assert fig.axes[0].get_xlim() == (-0.5, 0.5)


def test_many_runs_get_distinct_colours(tmp_path):
    dirs = [write_run(tmp_path, f"s{s}", history_rows(3, seed=s), seed=s) for s in range(11)]
    fig = plotting.figure(dirs)
    colours = {
        tuple(np.round(to_rgba(by_gid(fig, f"s{s}:best").get_color()), 4)) for s in range(11)
    }
    assert len(colours) == 11


@pytest.mark.parametrize(
    "target, lines",
    [
        ("475.0", {"target": 475.0}),
        ("300.0", {"target": 300.0, "threshold": 475.0}),
        ("inf", {"threshold": 475.0}),
    ],
)
def test_target_and_reward_threshold_lines(tmp_path, target, lines):
    fig = plotting.figure([write_run(tmp_path, "a", history_rows(3), target=target)])
    drawn = {
        line.get_gid(): line.get_ydata()[0]
        for line in fig.axes[0].lines
        if line.get_gid() in ("target", "threshold")
    }
    assert drawn == lines


def test_a_figure_that_cannot_be_written_whole_leaves_the_previous_one_intact(tmp_path):
    write_run(tmp_path / "populations", "a", history_rows(6))
    assert run_cli("plot", "a", "--out", "fig.png", cwd=tmp_path).returncode == 0
    before = (tmp_path / "fig.png").read_bytes()
    assert len(before) > 20_000
    result = run_cli(
        "plot",
        "a",
        "--x",
        "seconds",
        "--out",
        "fig.png",
        cwd=tmp_path,
        preexec_fn=file_size_limit(20_000),
    )
    assert one_line_error(result) == "evolve: error: --out fig.png: cannot write: File too large"
    assert (tmp_path / "fig.png").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png", "populations"]  # no temp file


def test_figures_get_the_mode_open_would_give_them(tmp_path):
    out = style.save(
        plotting.figure([write_run(tmp_path, "a", history_rows(3))]), tmp_path / "f.svg"
    )
    umask = os.umask(0o022)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask


def test_more_runs_than_one_axes_shows_get_a_panel_each_on_shared_axes(tmp_path):
    dirs = [write_run(tmp_path, f"s{s}", history_rows(3 + s, seed=s), seed=s) for s in range(7)]
    fig = plotting.figure(dirs, x="env_steps")
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert len(shown) == 7 and [ax.get_title() for ax in shown] == [f"seed {s}" for s in range(7)]
    assert len({ax.get_ylim() for ax in shown}) == 1 and len({ax.get_xlim() for ax in shown}) == 1
    for s, ax in enumerate(shown):
        assert [line.get_gid() for line in ax.lines[:2]] == [f"s{s}:best", f"s{s}:mean"]
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[0] == "best fitness so far"  # the panels' titles name the runs


def write_algorithm_run(parent, name, algorithm, seed):
    run_dir = write_run(parent, name, history_rows(4, seed=seed), seed=seed)
    text = (run_dir / "config.toml").read_text().replace('"ga"', f'"{algorithm}"')
    (run_dir / "config.toml").write_text(text.replace("[ga]\nsigma = 0.1\n", ""))
    return run_dir


def test_an_aggregate_of_many_algorithms_gets_a_panel_per_family(tmp_path):
    algorithms = ["ga", "neat", "random", "reinforce", "openai-es", "cma-es"]
    dirs = [write_algorithm_run(tmp_path, f"{a}{s}", a, s) for a in algorithms for s in range(2)]
    fig = plotting.figure(dirs, aggregate=True)
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in shown] == [
        "GA · NEAT · random",
        "policy gradients",
        "evolution strategies",
    ]
    own = [
        sorted(line.get_gid() for line in ax.lines if (line.get_gid() or "").endswith(":best"))
        for ax in shown
    ]
    assert own == [
        ["group0:best", "group1:best", "group2:best"],
        ["group3:best"],
        ["group4:best", "group5:best"],
    ]
    assert len({ax.get_ylim() for ax in shown}) == 1
    fewer = plotting.figure(dirs[:8], aggregate=True)  # 4 groups: one axes
    assert len(fewer.axes) == 1
