import json
import os

import numpy as np
from helpers import one_line_error, run_cli

import evolve
from evolve import compare as comparison


def test_compare_end_to_end_on_a_tiny_budget(tmp_path):
    result = run_cli(
        "compare",
        "--algos",
        "ga,reinforce",
        "--seeds",
        "2",
        "--max-env-steps",
        "3000",
        "--out",
        "cmp.svg",
        "--json",
        "--progress",
        cwd=tmp_path,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    progress = [line for line in result.stderr.splitlines() if line.startswith("compare: ")]
    assert progress[0] == f"compare: 0/4 runs done, {min(4, os.cpu_count() or 1)} at a time"
    assert [line.split(" runs done")[0] for line in progress[1:]] == [
        f"compare: {n}/4" for n in range(1, 5)
    ]
    assert all(" ETA " in line for line in progress[1:]) and progress[-1].endswith("ETA 0.0s")
    rows = json.loads(result.stdout)
    assert [r["algorithm"] for r in rows] == ["ga", "reinforce"]
    assert all(r["reached"].endswith("/2") and r["final_mean"] is not None for r in rows)
    assert (tmp_path / "cmp.svg").stat().st_size > 1000
    runs = sorted(p.name for p in (tmp_path / "populations").iterdir())
    assert len(runs) == 4 and all(name.startswith("compare-cartpole-v1-") for name in runs)
    for name in runs:
        history = (tmp_path / "populations" / name / "history.csv").read_text().splitlines()
        last_steps = int(history[-1].split(",")[1])
        assert (
            last_steps >= 3000
        )  # each run used its whole budget (the last generation may overshoot)


def test_compare_refuses_unknown_algorithms(tmp_path):
    result = run_cli("compare", "--algos", "ga,cmaes", cwd=tmp_path)
    assert result.returncode == 2
    assert result.stderr.strip() == (
        "evolve: error: --algos ga,cmaes: unknown algorithm cmaes (known: ga, neat, random, reinforce, "
        "openai-es, pgpe, cma-es, ars, ppo)"
    )


def test_eval_every_steps_measures_each_time_the_steps_pass_a_multiple(tmp_path):
    cfg = evolve.make_config(
        "cartpole",
        {
            "ga.pop_size": 8,
            "evaluation.episodes": 1,
            "run.generations": 8,
            "run.target": float("inf"),
            "run.eval_every": 0,
            "run.eval_every_steps": 300,
            "run.eval_episodes": 2,
        },
    )
    history = evolve.run(cfg, name="steps", directory=tmp_path).history
    steps = np.concatenate([[0], history["env_steps"]])
    crossed = steps[1:] // 300 > steps[:-1] // 300
    assert crossed.any() and not crossed.all()
    assert np.array_equal(~np.isnan(history["eval_return"]), crossed)


def test_a_run_that_never_measured_a_heldout_return_keeps_the_table_and_figure():
    measured = comparison.Curve(
        comparison.Job("ga", 0, "a"),
        np.array([100.0, 200.0]),
        np.array([1.0, 2.0]),
        np.array([10.0, 30.0]),
        475.0,
    )
    never = comparison.Curve(comparison.Job("neat", 0, "b"), *[np.zeros(0)] * 3, 475.0)
    fig = comparison.figure([measured, never], "CartPole-v1", 200)
    lines = {line.get_gid(): line for line in fig.axes[0].lines}
    assert list(lines["ga:env_steps:median"].get_ydata()) == [10.0, 30.0]
    assert not any(str(gid).startswith("neat") for gid in lines)
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[:2] == ["ga (1 seed)", "neat (0 seeds; 1 without a held-out return)"]
    rows = comparison.table([measured, never])
    assert [(r["algorithm"], r["final_mean"]) for r in rows] == [("ga", 30.0), ("neat", None)]
    assert "| neat | 0/1 | - | - | - |" in comparison.format_table(rows)


def test_the_table_gives_the_worst_seed_beside_each_median():
    def curve(seed, steps, returns):
        n = len(steps)
        return comparison.Curve(
            comparison.Job("ga", seed, f"s{seed}"),
            np.array(steps, float),
            np.arange(1.0, n + 1),
            np.array(returns, float),
            475.0,
        )

    solved = [curve(0, [100, 200], [10, 480]), curve(1, [100, 400], [20, 500])]
    rows = comparison.table([*solved, curve(2, [100, 300], [30, 600])])
    assert (rows[0]["env_steps_to_target"], rows[0]["env_steps_worst"]) == (300.0, 400.0)
    assert rows[0]["final_worst"] == 480.0
    text = comparison.format_table(rows)
    assert "| ga | 3/3 | 300 (worst 400) | 2.0 (worst 2.0) | 526.7 ± 52.5 (480.0) |" in text
    one_missed = comparison.table([*solved, curve(2, [100, 300], [30, 40])])
    assert "300 (worst not reached)" in comparison.format_table(one_missed)


def test_compare_of_runs_that_all_fail_prints_its_table_and_writes_its_figure(tmp_path):
    result = run_cli(
        "compare",
        "--env",
        "fake_envs:Overflowing-v0",  # every individual fails: no champion, no held-out return
        "--algos",
        "ga,random",
        "--seeds",
        "1",
        "--max-env-steps",
        "300",
        "--out",
        "cmp.png",
        "--json",
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    rows = json.loads(result.stdout)
    assert [(r["algorithm"], r["reached"], r["final_mean"]) for r in rows] == [
        ("ga", "0/1", None),
        ("random", "0/1", None),
    ]
    assert (tmp_path / "cmp.png").read_bytes().startswith(b"\x89PNG")


def test_compare_refuses_more_seeds_than_its_limit_at_once(tmp_path):
    result = run_cli("compare", "--seeds", "1000000000", cwd=tmp_path, timeout=30)
    assert one_line_error(result) == (
        "evolve: error: --seeds 1000000000: at most 1000 (each seed is one run of every algorithm)"
    )
    assert not (tmp_path / "populations").exists()


def curve(algorithm, seed, steps, returns, seconds=None):
    return comparison.Curve(
        comparison.Job(algorithm, seed, f"{algorithm}-s{seed}"),
        np.array(steps, float),
        np.array(seconds if seconds is not None else [s / 1000 for s in steps], float),
        np.array(returns, float),
        475.0,
    )


def drawn(fig, gid):
    found = [a for ax in fig.axes for a in [*ax.lines, *ax.collections] if a.get_gid() == gid]
    assert len(found) == 1, gid
    return found[0]


def test_every_point_is_the_median_and_range_of_all_seeds():
    """Solved seeds are held (and marked where they stopped); the curve ends at the first seed
    that stopped short of the target; the band never leaves the seeds' values."""
    curves = [
        curve("ga", 0, [100, 200, 300], [50, 200, 480]),  # solved at 300: held after
        curve("ga", 1, [150, 250, 400, 600], [20, 100, 300, 400]),  # budget spent at 600
        curve("ga", 2, [100, 300, 500], [80, 90, 490]),  # solved at 500: held
        curve("ga", 3, [120, 220, 650, 800], [10, 30, 60, 70]),  # its budget spent later
    ]
    fig = comparison.figure(curves, "CartPole-v1", 600)
    line = drawn(fig, "ga:env_steps:median")
    xs = line.get_xdata()
    assert xs[0] == 150 and xs[-1] == 600  # all seeds from 150; seed 1 stops short at 600
    per_seed = np.stack([[c.returns[c.env_steps <= x][-1] for x in xs] for c in curves])
    assert np.array_equal(line.get_ydata(), np.median(per_seed, axis=0))
    assert per_seed[0, -1] == 480.0  # seed 0 is held at its final return
    band = drawn(fig, "ga:env_steps:band").get_paths()[0].vertices
    assert band[:, 1].min() >= per_seed.min() and band[:, 1].max() <= per_seed.max()
    stops = drawn(fig, "ga:env_steps:stops").get_offsets().tolist()
    assert stops == [[300.0, 480.0], [500.0, 490.0]]
    assert drawn(fig, "ga:env_steps:cut").get_xdata() == [600.0]
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[0] == "ga (4 seeds)"
    assert "a seed reached its target\nand stopped (held after)" in legend


def test_a_crowded_comparison_gets_a_column_of_panels_per_family_on_one_y_axis():
    algorithms = ["ga", "neat", "random", "reinforce", "openai-es", "pgpe", "cma-es", "ars"]
    curves = [
        curve(a, s, [100, 200 + 10 * k], [10 * k, 20 * k + s])
        for k, a in enumerate(algorithms)
        for s in range(2)
    ]
    fig = comparison.figure(curves, "CartPole-v1", 200)
    assert len(fig.axes) == 6
    assert [ax.get_title() for ax in fig.axes[:3]] == [
        "GA · NEAT · random",
        "policy gradients",
        "evolution strategies",
    ]
    assert len({ax.get_ylim() for ax in fig.axes}) == 1
    top = [
        sorted(str(line.get_gid()) for line in ax.lines if str(line.get_gid()).endswith("median"))
        for ax in fig.axes[:3]
    ]
    assert top == [
        ["ga:env_steps:median", "neat:env_steps:median", "random:env_steps:median"],
        ["reinforce:env_steps:median"],
        [f"{a}:env_steps:median" for a in ["ars", "cma-es", "openai-es", "pgpe"]],
    ]
    assert len(comparison.figure(curves[:8], "CartPole-v1", 200).axes) == 2  # 4 algorithms
