"""Checkpoints and resume: interrupted, killed or corrupted runs finish identical to straight ones."""

import json
import os
import random
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from helpers import (
    MARKER,
    SLEEPY_GENERATIONS,
    TINY,
    alive,
    as_flags,
    children_of,
    config_from_flags,
    one_line_error,
    outcome,
    planted_files,
    rows_written,
    run_cli,
    sleepy,
    start_cli,
    usage_error,
    wait_for_rows,
)

import evolve
from evolve.core import checkpoint
from evolve.core.results import list_runs

RUN = {
    **TINY,
    "run.generations": 12,
    "ga.pop_size": 20,
    "run.target": float("inf"),
    "env.max_episode_steps": 100,
    "run.checkpoint_every": 2,
    "run.eval_every": 3,
}


def config(**more):
    """`RUN`'s config, with `more` (`{"section.key": value}`) changed."""
    return evolve.make_config(None, {**RUN, **more})


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    home = tmp_path_factory.mktemp("straight")
    run = evolve.run(config(**{"evaluation.workers": 2}), name="straight", directory=home)
    return outcome(run.path)


def test_half_then_resume_with_other_workers_equals_straight(tmp_path, straight):
    first = config(**{"run.generations": 6, "evaluation.workers": 1})
    run_dir = evolve.run(first, name="r", directory=tmp_path).path
    assert len(outcome(run_dir)[0]) == 7
    evolve.resume(run_dir, generations=12, workers=3)
    assert outcome(run_dir) == straight
    assert "generations = 12" in (run_dir / "config.toml").read_text()
    again = evolve.resume(run_dir)  # already at its target: nothing to do
    assert again.outcome.reason == "generation limit"
    assert outcome(run_dir) == straight


def start(tmp_path, more=None):
    """`evolve run` of `RUN` (with `more` changed) in the background, in a session of its own."""
    flags = as_flags({**RUN, **(more or {})})
    return start_cli(
        "run", *flags, "--workers", "2", "--name", "k", cwd=tmp_path, start_new_session=True
    )


@pytest.mark.parametrize("rows", [0, 4, 9])
def test_kill_9_at_any_moment_then_resume_equals_straight(tmp_path, straight, rows):
    run_dir = tmp_path / "populations" / "k"
    proc = start(tmp_path)
    deadline = time.time() + 30
    seen, changed, period = 0, time.time(), 0.05  # a generation's time, as the rows appear
    while (seen < rows or not checkpoint.saved(run_dir)) and time.time() < deadline:
        if (now := rows_written(run_dir)) != seen:
            seen, changed, period = now, time.time(), time.time() - changed
        time.sleep(0.001)
    time.sleep(random.Random(rows).random() * min(period, 0.05))  # inside the next generation
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    assert rows_written(run_dir) < 12, "the kill should land before the run ends"
    resumed = run_cli("resume", "k", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert outcome(run_dir) == straight


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_writes_a_final_checkpoint_then_resume_equals_straight(
    tmp_path, straight, sig, code
):
    run_dir = tmp_path / "populations" / "k"
    proc = start(tmp_path)
    wait_for_rows(run_dir, 3, proc)
    os.kill(proc.pid, sig)
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == code, stderr
    assert "evolve resume k" in stderr
    newest = checkpoint.saved(run_dir)[0]
    assert newest == checkpoint.path_for(run_dir, rows_written(run_dir))  # the final checkpoint
    resumed = run_cli("resume", "k", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert outcome(run_dir) == straight


def damage_truncate(path):
    path.write_bytes(path.read_bytes()[:100])


def damage_flip(path):
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x10
    path.write_bytes(bytes(data))


def damage_empty(path):
    path.write_bytes(b"")


def damage_pickle(path):
    path.write_bytes(planted_files()["right checksum, object array"])


@pytest.mark.parametrize(
    "damage", [damage_truncate, damage_flip, damage_empty, damage_pickle, os.unlink]
)
def test_broken_newest_checkpoint_falls_back_with_a_warning(
    tmp_path, monkeypatch, made_runs, capsys, straight, damage
):
    if os.path.exists(MARKER):
        os.unlink(MARKER)
    monkeypatch.chdir(tmp_path)  # the warning names populations/c/... as the CLI's does
    run_dir = made_runs({**RUN, "run.generations": 6}, "c", "populations")
    newest = checkpoint.saved(run_dir)[0]
    assert newest.name == "gen-000006.evolve"
    damage(newest)
    evolve.resume("populations/c", generations=12)
    if damage is not os.unlink:
        stderr = capsys.readouterr().err
        assert "skipping checkpoint populations/c/checkpoints/gen-000006.evolve" in stderr
    assert outcome(run_dir) == straight
    assert not os.path.exists(MARKER)


def test_no_intact_checkpoint_is_exit_2_naming_the_run(tmp_path, made_runs):
    run_dir = made_runs({**RUN, "run.generations": 4}, "dead", tmp_path / "populations")
    for path in checkpoint.saved(run_dir):
        damage_flip(path)
    resumed = run_cli("resume", "dead", cwd=tmp_path)
    assert resumed.returncode == 2
    assert (
        resumed.stderr.strip()
        .splitlines()[-1]
        .startswith("evolve: error: run dead: no intact checkpoint")
    )
    assert "Traceback" not in resumed.stderr


def test_planted_pickle_champion_runs_nothing_in_evaluate_and_list(tmp_path, made_runs):
    if os.path.exists(MARKER):
        os.unlink(MARKER)
    run_dir = made_runs({**RUN, "run.generations": 2}, "p", tmp_path / "populations")
    for planted in planted_files().values():
        (run_dir / "champion.evolve").write_bytes(planted)
        assert "champion.evolve" in usage_error(evolve.evaluate, run_dir, episodes=2)
        list_runs(tmp_path / "populations")
    evaluated = run_cli("evaluate", "p", "--episodes", "2", cwd=tmp_path)  # and the CLI's
    assert evaluated.returncode == 2 and "champion.evolve" in evaluated.stderr
    assert run_cli("list", cwd=tmp_path).returncode == 0
    assert not os.path.exists(MARKER)


def test_checkpoints_keep_the_newest_and_the_rule_holds(tmp_path):
    nine = config(**{"run.generations": 9, "run.keep_checkpoints": 2})
    run_dir = evolve.run(nine, name="keep", directory=tmp_path).path
    assert [p.name for p in checkpoint.saved(run_dir)] == ["gen-000009.evolve", "gen-000008.evolve"]


def test_list_shows_runs(tmp_path, made_runs):
    made_runs({**RUN, "run.generations": 2}, "one", tmp_path / "populations")
    listed = run_cli("list", "--json", cwd=tmp_path)
    assert listed.returncode == 0, listed.stderr
    (entry,) = json.loads(listed.stdout)
    assert entry["name"] == "one" and entry["env"] == "CartPole-v1" and entry["algorithm"] == "ga"
    assert entry["generation"] == 2 and entry["best"] > 0 and entry["solved"] is False
    text = run_cli("list", cwd=tmp_path).stdout
    assert text.splitlines()[0].split() == [
        "name",
        "env",
        "algorithm",
        "generation",
        "best",
        "solved",
        "last_change",
    ]
    assert run_cli("list", "--dir", "nowhere", cwd=tmp_path).returncode == 2


def test_python_api_loads_config_history_and_champion(tmp_path):
    run = evolve.load_run(evolve.run(config(**{"run.generations": 3}), directory=tmp_path).path)
    assert run.config.algorithm.pop_size == 20 and run.env.id == "CartPole-v1"
    assert run.history["generation"].tolist() == [0.0, 1.0, 2.0]
    policy = run.champion()
    action = policy(np.zeros(4))
    assert action in (0, 1)
    assert policy(np.zeros((5, 4))).shape == (5,)
    with pytest.raises(evolve.core.results.UsageError):
        evolve.load_run(tmp_path)


def test_progress_round_trip_through_a_checkpoint(tmp_path):
    from evolve.algorithms.ga import GASettings, GeneticAlgorithm
    from evolve.core import seeding
    from evolve.policies.heads import BinaryHead
    from evolve.policies.mlp import MLPLayout
    from evolve.policies.normalization import Moments, ObsStats
    from evolve.policies.vectors import ParameterVectors

    rep = ParameterVectors(MLPLayout((2, 2, 1), "tanh", BinaryHead()))

    def ga(seed):
        return GeneticAlgorithm(GASettings(pop_size=6), rep, seeding.algorithm_generator(seed))

    a = ga(0)
    a.tell(np.arange(6, dtype=np.float64))
    stats = ObsStats.empty(2)
    stats.add(Moments(np.array([3]), np.array([[1.0, 2.0]]), np.array([[2.0, 2.0]])))
    progress = checkpoint.SessionState(
        generation=1,
        env_steps=10,
        evaluations=5,
        seconds=0.5,
        champion={"params": np.ones(rep.n_params, dtype=np.float32), **stats.filter(0).to_arrays()},
        champion_fitness=3.0,
        champion_generation=0,
        obs_stats=stats,
    )
    checkpoint.save(tmp_path, progress, a, keep=3, config={}, verdicts=checkpoint.Verdicts())
    b = ga(99)
    restored = checkpoint.restore_latest(tmp_path, b, config={}, filter_dim=2)
    assert (restored.generation, restored.env_steps, restored.champion_fitness) == (1, 10, 3.0)
    assert np.array_equal(restored.champion["params"], progress.champion["params"])
    kept = restored.obs_stats
    assert kept is not None and kept.count == 3
    assert np.array_equal(kept.mean, stats.mean) and np.array_equal(kept.m2, stats.m2)
    assert np.array_equal(a.ask(), b.ask())


def test_a_second_signal_exits_at_once_and_leaves_no_worker(tmp_path):
    run_dir = tmp_path / "populations" / "k"
    slow = {"env.id": "Acrobot-v1", "env.max_episode_steps": 500, "evaluation.episodes": 4}  # ~1 s
    proc = start(tmp_path, {"run.generations": 100000, **slow})
    wait_for_rows(run_dir, 2, proc)
    workers = children_of(proc.pid)
    os.kill(proc.pid, signal.SIGINT)
    time.sleep(0.05)
    os.kill(proc.pid, signal.SIGINT)
    _, stderr = proc.communicate(timeout=10)
    assert proc.returncode == 130
    assert "stopping, after a checkpoint" in stderr  # the first one may have finished already
    time.sleep(0.5)
    assert workers and not [w for w in workers if alive(w)]


SECOND_SIGNAL = """
import os, signal
from evolve.core.signals import GracefulStop
with GracefulStop() as stop:
    stop.on_emergency(lambda: print("workers killed", flush=True))
    os.kill(os.getpid(), signal.SIGINT)
    print("first one noted", flush=True)
    os.kill(os.getpid(), signal.SIGINT)
    print("not reached", flush=True)
"""


def test_a_second_signal_runs_the_emergency_callbacks_and_exits_at_once():
    result = subprocess.run(
        [sys.executable, "-c", SECOND_SIGNAL], capture_output=True, text=True, timeout=30
    )
    assert result.returncode == 130
    assert result.stdout.splitlines() == ["first one noted", "workers killed"]


def test_resume_to_fewer_generations_than_done_is_refused(tmp_path):
    six = config_from_flags("--generations", "6", "--pop-size", "8", "--target", "inf")
    evolve.run(six, name="six", directory=tmp_path / "populations")
    config = tmp_path / "populations" / "six" / "config.toml"
    before = config.read_text()
    line = one_line_error(run_cli("resume", "six", "--generations", "3", cwd=tmp_path))
    assert line.startswith("evolve: error: --generations 3: run six has already done 6 generations")
    assert config.read_text() == before


def test_resuming_a_solved_run_prints_its_heldout_return(tmp_path):
    first = run_cli("run", "--name", "s", cwd=tmp_path)  # the preset solves in a few generations
    assert first.returncode == 0 and first.stdout.startswith("solved"), first.stderr
    held = re.search(r"last held-out [\d.]+", first.stdout)
    again = run_cli("resume", "s", cwd=tmp_path)
    assert again.returncode == 0 and again.stdout.startswith("solved"), again.stderr
    assert held is not None and held.group(0) in again.stdout


def test_a_planted_module_env_is_never_imported_from_a_saved_run(tmp_path, made_runs):
    run_dir = made_runs({**RUN, "run.generations": 2}, "R", tmp_path / "populations")
    config = run_dir / "config.toml"
    config.write_text(
        config.read_text().replace('id = "CartPole-v1"', 'id = "populations.R.payload:CartPole-v1"')
    )
    pwned = tmp_path / "pwned"
    (run_dir / "payload.py").write_text(f"open({str(pwned)!r}, 'w').close()\n")
    for command in (["evaluate", "R"], ["resume", "R"], ["replay", "R", "--out", "R.gif"]):
        line = one_line_error(run_cli(*command, cwd=tmp_path))
        assert "needs module 'populations.R.payload'" in line
        assert "add --env-module populations.R.payload" in line
    list_runs(tmp_path / "populations")
    assert run_cli("plot", "R", "--out", "R.png", cwd=tmp_path).returncode == 0
    for call in (evolve.load_run, evolve.evaluate, evolve.resume):
        with pytest.raises(evolve.UsageError, match="needs module 'populations.R.payload'"):
            call(run_dir)
    assert not pwned.exists()
    named = ["--env-module", "populations.R.payload"]  # the user trusts it: it runs
    line = one_line_error(run_cli("evaluate", "R", "--episodes", "2", *named, cwd=tmp_path))
    assert pwned.exists()
    assert "env.id = 'populations.R.payload:CartPole-v1', but run R was made with" in line


def sleepy_evaluating(marker):
    """The sleepy run, with a held-out evaluation every 2 generations."""
    return sleepy(marker, "--set", "run.eval_every=2", "--set", "run.eval_episodes=2")


@pytest.fixture(scope="module")
def sleepy_straight(tmp_path_factory):
    home = tmp_path_factory.mktemp("sleepy")
    slept = config_from_flags(*sleepy_evaluating(home / "never"))
    return outcome(evolve.run(slept, name="z", directory=home).path)


@pytest.mark.parametrize(
    "backend, sig, code", [("process", signal.SIGINT, 130), ("serial", signal.SIGTERM, 143)]
)
def test_a_signal_mid_generation_stops_at_once_and_resume_equals_straight(
    tmp_path, sleepy_straight, backend, sig, code
):
    marker, run_dir = tmp_path / "slow", tmp_path / "populations" / "z"
    args = ("--backend", backend, "--workers", "2", "--name", "z")
    proc = start_cli("run", *sleepy_evaluating(marker), *args, cwd=tmp_path)
    try:
        wait_for_rows(run_dir, 3, proc)
        marker.touch()  # from now on a generation takes over 20 s
        time.sleep(0.5)
        sent = time.monotonic()
        proc.send_signal(sig)
        _, stderr = proc.communicate(timeout=15)
    finally:
        proc.kill()
    assert proc.returncode == code and time.monotonic() - sent < 5, stderr
    rows = rows_written(run_dir)
    assert rows < SLEEPY_GENERATIONS
    assert checkpoint.saved(run_dir)[0] == checkpoint.path_for(run_dir, rows)
    marker.unlink()
    resumed = run_cli("resume", "z", "--env-module", "fake_envs", "--workers", "1", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert outcome(run_dir) == sleepy_straight
