"""Progress: generations of the budget, elapsed and ETA, on a terminal, piped, in a notebook bar."""

import io
import os
import pty
import re
import select
import subprocess

import pytest
from helpers import run_cli, start_cli

import evolve
from evolve.core.eta import Budget, Pace

TINY = ("--pop-size", "6", "--target", "1e9")
LINE = re.compile(r"^gen (\d+)/(\d+)  best .* steps/s .*s  ETA \S+$")


def test_the_eta_follows_the_recent_generations_not_the_average():
    pace = Pace(Budget(generations=40), generation=0, env_steps=0, seconds=0.0, window=5)
    for generation in range(1, 11):  # 1 s each, then 10 s each
        pace.add(generation, generation * 100, float(generation))
    for generation in range(11, 21):
        pace.add(generation, generation * 100, 10.0 + (generation - 10) * 10.0)
    assert pace.done(20, 2000) == "20/40"
    assert pace.remaining(20, 2000) == pytest.approx(20 * 10.0)


def test_an_env_step_budget_that_ends_the_run_first_is_shown_as_its_share():
    budget = Budget(generations=10**9, env_steps=1_500_000)
    pace = Pace(budget, generation=0, env_steps=0, seconds=0.0)
    assert pace.done(0, 0) == "  0% of 1.5M env steps"  # no pace yet: a limit it cannot reach
    pace.add(10, 150_000, 30.0)
    assert pace.done(10, 150_000) == " 10% of 1.5M env steps"
    assert pace.remaining(10, 150_000) == pytest.approx(90 * 3.0)
    both = Pace(Budget(generations=20, env_steps=1_500_000), 0, 0, 0.0)
    both.add(10, 150_000, 30.0)  # the generation limit comes first at this pace
    assert both.done(10, 150_000) == "10/20"
    assert both.remaining(10, 150_000) == pytest.approx(30.0)


def test_progress_lines_on_a_pipe_only_with_progress_and_without_terminal_codes(tmp_path):
    shown = run_cli("run", "--name", "p", "--generations", "3", *TINY, "--progress", cwd=tmp_path)
    assert shown.returncode == 0, shown.stderr
    lines = shown.stderr.splitlines()
    assert [LINE.match(line).groups() for line in lines] == [("1", "3"), ("2", "3"), ("3", "3")]
    assert "\r" not in shown.stderr and "\x1b" not in shown.stderr
    resumed = run_cli("resume", "p", "--generations", "5", "--progress", cwd=tmp_path)
    assert [LINE.match(line).groups() for line in resumed.stderr.splitlines()] == [
        ("4", "5"),
        ("5", "5"),
    ]
    silent = run_cli("run", "--name", "q", "--generations", "3", *TINY, cwd=tmp_path)
    assert silent.returncode == 0 and silent.stderr == ""  # a pipe, as before: no lines


def _on_a_terminal(tmp_path, *args):
    """The CLI's stderr when it is a pseudo-terminal, and its exit code."""
    primary, secondary = pty.openpty()
    process = start_cli(*args, cwd=tmp_path, stderr=secondary, stdout=subprocess.DEVNULL)
    os.close(secondary)
    output = b""
    while True:
        ready, _, _ = select.select([primary], [], [], 120)
        try:
            chunk = os.read(primary, 4096) if ready else b""
        except OSError:  # the terminal's other end closed: the process is done
            chunk = b""
        if not chunk:
            break
        output += chunk
    os.close(primary)
    return output.decode(), process.wait(timeout=60)


def test_progress_lines_on_a_terminal(tmp_path):
    text, code = _on_a_terminal(tmp_path, "run", "--name", "t", "--generations", "3", *TINY)
    assert code == 0, text
    lines = text.replace("\x1b[K", "").splitlines()
    assert [LINE.match(line.strip()).groups() for line in lines] == [
        ("1", "3"),
        ("2", "3"),
        ("3", "3"),
    ]
    assert text.count("\x1b[K") == 3  # each line clears what a live line left
    quiet, code = _on_a_terminal(tmp_path, "run", "--name", "u", "--generations", "2", "--quiet")
    assert code == 0 and quiet == ""


def test_the_notebook_bar_counts_generations_or_env_steps(tmp_path):
    out = io.StringIO()
    cfg = evolve.make_config(
        "cartpole", {"ga.pop_size": 6, "run.generations": 3, "run.target": 1e9}
    )
    evolve.run(cfg, directory=tmp_path, reporters=[evolve.ProgressBar(file=out, ascii=True)])
    final = out.getvalue().split("\r")[-1]
    assert "3/3" in final and "gen" in final and "best=" in final, final
    out = io.StringIO()
    budget = {"ga.pop_size": 6, "run.max_env_steps": 2000, "run.target": 1e9}
    cfg = evolve.make_config("cartpole", budget)
    evolve.run(cfg, directory=tmp_path, reporters=[evolve.ProgressBar(file=out, ascii=True)])
    final = out.getvalue().split("\r")[-1]
    assert "2.00k/2.00k" in final and "env steps" in final and "gen=" in final, final
