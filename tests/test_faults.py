"""Fault injection: dying, hanging and orphaned workers, full disks, unwritable directories."""

import errno
import os
import signal
import subprocess
import time

import pytest
from helpers import (
    LONG_RUN,
    alive,
    children_of,
    config_from_flags,
    history,
    one_line_error,
    run_cli,
    start_cli,
    wait_for_rows,
)

import evolve
from evolve import cli
from evolve.core import store
from evolve.errors import RunFailure

RUN = [
    "--env",
    "fake_envs:Faulty-v0",
    "--generations",
    "3",
    "--pop-size",
    "12",
    "--episodes",
    "2",
    "--workers",
    "2",
    "--set",
    "run.eval_episodes=2",
]


@pytest.fixture(scope="module")
def undisturbed(tmp_path_factory):
    home = tmp_path_factory.mktemp("undisturbed")
    marker = home / "already-faulted"
    marker.touch()
    faulty = ("--set", f"env.kwargs.marker='{marker}'", "--set", "env.kwargs.mode='kill'")
    return history(evolve.run(config_from_flags(*RUN, *faulty), name="u", directory=home).path)


@pytest.mark.parametrize("mode", ["kill", "segv", "hang"])
def test_a_worker_that_dies_or_hangs_once_is_replaced_and_results_are_identical(
    tmp_path, undisturbed, capsys, mode
):
    marker = tmp_path / "faulted"
    started = time.monotonic()
    faulty = config_from_flags(
        *RUN,
        "--set",
        f"env.kwargs.marker='{marker}'",
        "--set",
        f"env.kwargs.mode='{mode}'",
        "--set",
        "evaluation.chunk_timeout=3",
    )
    run = evolve.run(faulty, name="f", directory=tmp_path / "populations")
    stderr = capsys.readouterr().err
    assert marker.exists(), "the fault should have happened"
    expected = {"kill": "SIGKILL", "segv": "SIGSEGV", "hang": "deadline"}[mode]
    assert expected in stderr and "retrying" in stderr, stderr
    assert history(run.path) == undisturbed
    print(f"{mode}: recovered run took {time.monotonic() - started:.1f} s")


@pytest.mark.parametrize("mode", ["kill", "hang"])
def test_a_chunk_that_always_kills_its_worker_fails_after_bounded_retries(tmp_path, mode):
    result = run_cli(
        "run",
        *RUN,
        "--set",
        f"env.kwargs.mode='{mode}'",
        "--set",
        "evaluation.chunk_timeout=1",
        "--set",
        "evaluation.retries=1",
        "--name",
        "always",
        cwd=tmp_path,
    )
    assert result.returncode == 1
    line = result.stderr.strip().splitlines()[-1]
    assert line.startswith("evolve: error: generation 0: individuals ")
    assert "failed 2 times on fake_envs:Faulty-v0" in line and "Traceback" not in result.stderr
    run_dir = tmp_path / "populations" / "always"
    assert (run_dir / "checkpoints" / "gen-000000.evolve").exists()  # the last checkpoint is intact
    assert store.load(run_dir / "checkpoints" / "gen-000000.evolve", "checkpoint")


def test_workers_exit_when_the_main_process_is_killed(tmp_path):
    proc = start_cli(
        *LONG_RUN,
        "--workers",
        "2",
        "--name",
        "orphan",
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    wait_for_rows(tmp_path / "populations" / "orphan", 2)
    workers = children_of(proc.pid)
    assert len(workers) == 2
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    started = time.monotonic()
    while [w for w in workers if alive(w)]:
        assert time.monotonic() - started < 3, "workers outlived their parent"
        time.sleep(0.05)
    print(f"orphans gone {time.monotonic() - started:.2f} s after the parent's death")


def test_full_disk_during_checkpointing_is_one_clear_error_and_keeps_the_last_checkpoint(
    tmp_path, monkeypatch, capsys
):
    real_save = store.save

    def failing_save(path, kind, arrays, meta):
        if kind == "checkpoint" and meta["generation"] >= 4:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_save(path, kind, arrays, meta)

    monkeypatch.setattr(store, "save", failing_save)
    code = cli.main(
        [
            "run",
            "--generations",
            "10",
            "--pop-size",
            "10",
            "--episodes",
            "2",
            "--backend",
            "serial",
            "--checkpoint-every",
            "2",
            "--target",
            "inf",
            "--dir",
            str(tmp_path),
            "--name",
            "full",
        ]
    )
    assert code == 1
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert line == (
        f"evolve: error: cannot write checkpoint gen-000004.evolve in {tmp_path / 'full'}: "
        "No space left on device; gen-000002.evolve is intact"
    )
    monkeypatch.setattr(store, "save", real_save)
    assert cli.main(["resume", "full", "--dir", str(tmp_path), "--quiet"]) == 0


def test_a_run_directory_moved_mid_run_names_its_newest_checkpoint(tmp_path):
    moved = tmp_path / "moved"

    def move_after_generation_2(row):
        if row.generation == 2:
            (tmp_path / "m").rename(moved)

    overrides = {
        "ga.pop_size": 6,
        "run.generations": 8,
        "run.checkpoint_every": 1,
        "run.target": float("inf"),
        "evaluation.backend": "serial",
    }
    with pytest.raises(RunFailure) as failure:
        evolve.run(
            evolve.make_config(None, overrides),
            name="m",
            directory=tmp_path,
            reporters=[move_after_generation_2],
        )
    assert str(failure.value).endswith(
        "the run directory is gone (moved or deleted?): its gen-000002.evolve was intact"
    )
    assert (moved / "checkpoints" / "gen-000002.evolve").is_file()


def test_unwritable_populations_directory_is_exit_2(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    line = one_line_error(run_cli("run", "--dir", str(blocker / "pops"), cwd=tmp_path))
    assert "cannot create a run directory in" in line and "a-file" in line
