"""What a run was made on: recorded in every checkpoint and champion, checked at resume."""

import json
import logging

import pytest
from helpers import history, signed

import evolve
from evolve.core import checkpoint, machine, store

TINY = {
    "run.generations": 4,
    "run.checkpoint_every": 2,
    "run.target": float("inf"),
    "ga.pop_size": 8,
    "evaluation.episodes": 2,
    "env.max_episode_steps": 60,
}


def tiny_run(tmp_path, name, generations=4):
    cfg = evolve.make_config(None, TINY | {"run.generations": generations})
    return evolve.run(cfg, name=name, directory=tmp_path)


def test_every_checkpoint_and_the_champion_record_the_machine(tmp_path):
    run = tiny_run(tmp_path, "m")
    for path in [*checkpoint.saved(run.path), run.path / "champion.evolve"]:
        kind = "champion" if path.name == "champion.evolve" else "checkpoint"
        _, meta = store.load(path, kind)
        assert meta["made_on"] == machine.record()
    assert set(machine.COMPARED) < set(machine.record())
    assert machine.record()["numpy_cpu_features"]  # numpy's kernels' features are known


def made_elsewhere(path, **changes):
    """Rewrite a checkpoint as if made on a machine differing by `changes` (a valid checksum)."""
    line, _, payload = path.read_bytes().partition(b"\n")
    header = json.loads(line)
    del header["sha256"]
    header["made_on"] = header["made_on"] | changes
    path.write_bytes(signed(header, payload))


def resume_warnings(caplog, run_dir):
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="evolve"):
        evolve.resume(run_dir, generations=4)
    return [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]


def test_a_resume_elsewhere_warns_once_in_one_line_and_gives_the_same_run(tmp_path, caplog):
    straight = history(tiny_run(tmp_path, "straight").path)
    run_dir = tiny_run(tmp_path, "moved", generations=2).path
    newest = checkpoint.saved(run_dir)[0]
    made_elsewhere(newest, numpy="1.0.0", numpy_cpu_features="SSE3 (a test)")
    here = machine.record()
    warnings = resume_warnings(caplog, run_dir)
    assert warnings == [
        f"run moved was made on another machine (numpy 1.0.0 -> {here['numpy']}; "
        f"numpy_cpu_features SSE3 (a test) -> {here['numpy_cpu_features']}): its continuation here "
        "will not be bit-identical to one there"
    ]
    assert history(run_dir) == straight  # only a warning: the same machine, in truth


def test_a_resume_on_the_same_machine_or_from_an_older_checkpoint_does_not_warn(tmp_path, caplog):
    run_dir = tiny_run(tmp_path, "same", generations=2).path
    assert resume_warnings(caplog, run_dir) == []
    older = tiny_run(tmp_path, "older", generations=2).path
    newest = checkpoint.saved(older)[0]
    line, _, payload = newest.read_bytes().partition(b"\n")
    header = json.loads(line)
    del header["sha256"], header["made_on"]  # as checkpoints were written before the record
    newest.write_bytes(signed(header, payload))
    assert resume_warnings(caplog, older) == []


def test_an_engine_counts_only_for_the_envs_built_on_it():
    cartpole = machine.keys_for("gymnasium.envs.classic_control.cartpole:CartPoleEnv")
    hopper = machine.keys_for("gymnasium.envs.mujoco.hopper_v5:HopperEnv")
    assert "mujoco" in hopper and "box2d" not in hopper
    assert not {"mujoco", "box2d"} & set(cartpole) and "numpy" in cartpole
    assert machine.keys_for("my_envs:Robot") == machine.COMPARED  # a user's env: every engine
    assert machine.differences({"mujoco": "1"}, {"mujoco": "2"}, keys=cartpole) == []


@pytest.mark.parametrize("bad", [[], "x86_64", {"numpy": 2}])
def test_a_checkpoint_with_a_malformed_machine_record_is_not_intact(tmp_path, caplog, bad):
    run_dir = tiny_run(tmp_path, "bad", generations=2).path
    newest = checkpoint.saved(run_dir)[0]
    line, _, payload = newest.read_bytes().partition(b"\n")
    header = json.loads(line)
    del header["sha256"]
    newest.write_bytes(signed(header | {"made_on": bad}, payload))
    warnings = resume_warnings(caplog, run_dir)
    assert any("made_on" in w and newest.name in w for w in warnings)
