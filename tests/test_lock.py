"""The writer's lock: one writer per run directory, readers never blocked, no stale lock."""

import os
import signal
import subprocess
import sys
import time

import pytest
from helpers import LONG_RUN, alive, one_line_error, run_cli, start_cli, wait_for_rows

import evolve
from evolve.core import lock
from evolve.errors import UsageError

TAKE_THE_LOCK = """
import sys
from pathlib import Path
from evolve.core import lock
with lock.writing(Path(sys.argv[1])):
    pass
"""
SMALL = ["--pop-size", "10", "--episodes", "2", "--max-episode-steps", "100"]


@pytest.fixture
def running(tmp_path):
    """A run `L` still going (2 workers), and its process."""
    proc = start_cli(
        *LONG_RUN, *SMALL, "--workers", "2", "--name", "L", cwd=tmp_path, start_new_session=True
    )
    wait_for_rows(tmp_path / "populations" / "L", 2, proc)
    yield proc
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=10)


def test_a_second_writer_is_refused_at_once_naming_the_run_and_its_process(tmp_path, running):
    started = time.time()
    line = one_line_error(run_cli("resume", "L", "--workers", "1", cwd=tmp_path))
    assert f"run L is being written by process {running.pid}" in line
    assert time.time() - started < 30
    with pytest.raises(UsageError, match=f"by process {running.pid}"):
        evolve.resume(tmp_path / "populations" / "L", workers=1)
    assert running.poll() is None, "the writer goes on"


def test_readers_work_while_a_run_is_written(tmp_path, running):
    for args in (["list"], ["evaluate", "L", "--episodes", "2"], ["plot", "L", "--out", "L.png"]):
        result = run_cli(*args, cwd=tmp_path)
        assert result.returncode == 0, result.stderr
    assert len(evolve.load_run(tmp_path / "populations" / "L").history["generation"]) >= 2


def test_a_killed_writer_leaves_no_lock_even_while_its_workers_linger(tmp_path, running):
    run_dir = tmp_path / "populations" / "L"
    os.kill(running.pid, signal.SIGKILL)  # the main process only: its forked workers remain
    running.wait(timeout=10)
    with lock.writing(run_dir):
        pass


def test_a_forked_child_does_not_keep_the_lock(tmp_path):
    with lock.writing(tmp_path):
        child = os.fork()
        if child == 0:
            time.sleep(30)
            os._exit(0)
    try:
        assert alive(child)
        other = subprocess.run(
            [
                sys.executable,
                "-c",
                TAKE_THE_LOCK,
                str(tmp_path),
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert other.returncode == 0, other.stderr
    finally:
        os.kill(child, signal.SIGKILL)
        os.waitpid(child, 0)


def test_the_lock_file_is_never_a_symlink(tmp_path):
    (tmp_path / "elsewhere").write_text("")
    os.symlink(tmp_path / "elsewhere", tmp_path / "run.lock")
    with pytest.raises(UsageError, match="run.lock: is a symbolic link"):
        with lock.writing(tmp_path):
            pass
    assert (tmp_path / "elsewhere").read_text() == ""
