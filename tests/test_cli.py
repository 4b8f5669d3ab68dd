"""The CLI through subprocess, with tiny budgets."""

import json
import signal
import subprocess
import sys
import time

import pytest
from helpers import (
    LONG_RUN,
    TESTS,
    alive,
    as_flags,
    children_of,
    one_line_error,
    run_cli,
    start_cli,
    wait_for_rows,
)
from helpers import TINY as TINY_RUN

import evolve

TINY = as_flags(TINY_RUN)


def test_run_then_evaluate(tmp_path):
    result = run_cli("run", *TINY, "--workers", "2", "--name", "tiny", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    run_dir = tmp_path / "populations" / "tiny"
    assert {"config.toml", "history.csv", "run.log", "champion.evolve"} <= {
        p.name for p in run_dir.iterdir()
    }
    header, *rows = (run_dir / "history.csv").read_text().splitlines()
    assert (
        header
        == "generation,env_steps,evaluations,seconds,best,mean,median,std,min,failed,eval_return"
    )
    assert len(rows) == 2 and rows[-1].split(",")[-1] != ""  # eval_every = 2
    assert "ForkProcess" in (run_dir / "run.log").read_text()  # worker records reach the log
    config_text = (run_dir / "config.toml").read_text()
    assert "pop_size = 10" in config_text and "target = 475.0" in config_text

    evaluated = run_cli("evaluate", "tiny", "--episodes", "5", "--json", cwd=tmp_path)
    assert evaluated.returncode == 0, evaluated.stderr
    report = json.loads(evaluated.stdout)
    assert {"mean", "std", "min", "max", "episodes", "solved", "seed"} <= set(report)
    assert report["episodes"] == 5

    printed = result.stdout.split()[-1]  # the run's last line ends with its directory
    assert printed == "populations/tiny"
    by_path = run_cli("evaluate", printed, "--episodes", "5", "--json", cwd=tmp_path)
    assert json.loads(by_path.stdout) == report, by_path.stderr


def test_evaluate_basic_policy():
    result = run_cli("evaluate", "--policy", "basic", "--env", "CartPole-v1", "--json", cwd=TESTS)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["episodes"] == 100 and not report["solved"]
    assert 30 < report["mean"] < 60  # the classic rule keeps the pole up for about 40 steps
    text = run_cli("evaluate", "--policy", "basic", cwd=TESTS)
    assert "mean" in text.stdout and "not solved (threshold 475)" in text.stdout


def test_module_colon_id_env_with_serial_backend(tmp_path):
    result = run_cli(
        "run",
        "--env",
        "fake_envs:Counter-v0",
        *TINY,
        "--backend",
        "serial",
        "--name",
        "fake",
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    workers = {"env.id": "fake_envs:Counter-v0", "evaluation.workers": 2}
    evolve.run(evolve.make_config(None, {**TINY_RUN, **workers}), name="fake2", directory=tmp_path)


@pytest.mark.parametrize(
    "args, expected",
    [
        (["run", "--set", "ga.sigma=-1"], "--set ga.sigma=-1: ga.sigma = -1: must be >= 0.0"),
        (["run", "--pop-size", "0"], "--pop-size: ga.pop_size = 0: must be >= 2"),
        (["run", "--env", "Nope-v9"], "--env: env.id = 'Nope-v9'"),
        (["run", "--env", "fake_envs:DictObs-v0"], "observation space Dict"),
        (["run", "no-such-preset"], "neither a config file nor a preset"),
        (["run", "--generations", "many"], "invalid int value"),
        (["run", "--backend", "gpu"], "invalid choice"),
        (["evaluate", "no-such-run"], "no run 'no-such-run'"),
        (["evaluate"], "evaluate takes a run NAME or --policy NAME"),
        (["evaluate", "--policy", "basic", "--env", "Acrobot-v1"], "plays CartPole only"),
        (["evaluate", "--policy", "basic", "--episodes", "0"], "--episodes 0: must be >= 1"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, expected):
    assert expected in one_line_error(run_cli(*args, cwd=tmp_path))


def test_bad_config_file_names_the_file(tmp_path):
    path = tmp_path / "my.toml"
    path.write_text('[ga]\nsigma = "big"\n')
    assert one_line_error(run_cli("run", str(path), cwd=tmp_path)).endswith(
        "my.toml: ga.sigma = 'big': must be a number"
    )


def test_existing_run_name_is_refused(tmp_path):
    (tmp_path / "populations" / "taken").mkdir(parents=True)
    assert "already exists" in one_line_error(run_cli("run", "--name", "taken", cwd=tmp_path))


def test_env_that_raises_fails_the_run_naming_env_and_message(tmp_path):
    raising = {"env.id": "fake_envs:Raising-v0", "evaluation.workers": 2}
    with pytest.raises(evolve.RunFailure) as failed:
        evolve.run(
            evolve.make_config(None, {**TINY_RUN, **raising}), name="boom", directory=tmp_path
        )
    line = str(failed.value)
    assert "\n" not in line and "fake_envs:Raising-v0" in line and "boom in step" in line
    assert "Traceback" in (tmp_path / "boom" / "run.log").read_text()


def test_nan_individuals_are_warned_about_and_the_run_goes_on(tmp_path, capsys):
    nan = {"env.id": "fake_envs:NaNLate-v0", "evaluation.backend": "serial"}
    evolve.run(evolve.make_config(None, {**TINY_RUN, **nan}), name="nan", directory=tmp_path)
    stderr = capsys.readouterr().err
    assert "failed on fake_envs:NaNLate-v0: NaN/inf in the observation" in stderr
    rows = (tmp_path / "nan" / "history.csv").read_text().splitlines()[1:]
    assert any(int(row.split(",")[9]) > 0 for row in rows)


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signals_exit_with_their_code_and_leave_no_process(tmp_path, sig, code):
    proc = start_cli(*LONG_RUN, "--workers", "2", "--name", "long", cwd=tmp_path)
    wait_for_rows(tmp_path / "populations" / "long", 2, proc)
    workers = children_of(proc.pid)
    assert workers, "the run should have worker processes"
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, stderr
    time.sleep(0.5)
    assert not [w for w in workers if alive(w)]


@pytest.mark.slow
def test_reinforce_solves_cartpole_within_its_budget(tmp_path):
    result = run_cli(
        "run",
        "--algo",
        "reinforce",
        "--seed",
        "0",
        "--max-env-steps",
        "1500000",
        "--name",
        "pg",
        cwd=tmp_path,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("solved: CartPole-v1 with reinforce")
    config_text = (tmp_path / "populations" / "pg" / "config.toml").read_text()
    assert "hidden = [5]" in config_text and 'activation = "elu"' in config_text
    assert "discount = 0.95" in config_text and "episodes = 10" in config_text


def test_progress_line_shows_generation_best_mean_steps_rate_and_time():
    import io

    from evolve.core.history import Row
    from evolve.core.reporters import ProgressLine

    out = io.StringIO()
    line = ProgressLine(out)
    line.end_generation(Row(3, 1_234_567, 600, 2.5, 500.0, 123.25, 100.0, 5.0, 9.0, 0, 498.5))
    text = out.getvalue()
    assert text.endswith("\n") and text.count("\n") == 1
    for part in (
        "gen    4  best",  # generations done, no total without a session
        "best   500.00",
        "mean   123.25",
        "env steps  1.23M",
        "steps/s",
        "2.5s",
        "held-out   498.50",
    ):
        assert part in text, (part, text)


def test_a_long_generation_shows_its_evaluation_progress_in_place():
    import io

    from evolve.core.history import Row
    from evolve.core.reporters import ProgressLine

    out = io.StringIO()
    line = ProgressLine(out, live_after=0.0, in_place=True)
    line.evaluation_progress(7, 3, 8, 45_000)
    line.evaluation_progress(7, 4, 8, 60_000)
    line.end_generation(Row(7, 120_000, 65, 9.0, 1.0, 0.5, 0.5, 0.1, 0.0, 0, None))
    text = out.getvalue()
    assert text.count("\n") == 1 and text.count("\r") == 3  # two live updates, then the row
    assert "gen    8  evaluating: 4/8 chunks, 60k env steps" in text and "steps/s" in text
    assert text.rsplit("\r", 1)[1].startswith("gen    8  best")
    quiet = io.StringIO()
    ProgressLine(quiet, live_after=60.0, in_place=True).evaluation_progress(7, 3, 8, 45_000)
    assert quiet.getvalue() == ""  # short generations show no live line
    log = io.StringIO()
    ProgressLine(log, live_after=0.0).evaluation_progress(7, 3, 8, 45_000)
    assert log.getvalue() == ""  # not a terminal: nothing rewritten in place


INTERRUPTED_IMPORT = """
import os, signal, sys
class Interrupt:
    def find_spec(self, name, path, target=None):
        if name == sys.argv[1]:
            os.kill(os.getpid(), signal.SIGINT)
sys.meta_path.insert(0, Interrupt())
from evolve.cli import main
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.parametrize("module", ["evolve.algorithms", "numpy", "evolve.api"])
def test_ctrl_c_while_importing_is_one_line_and_exit_130(tmp_path, module):
    result = subprocess.run(
        [sys.executable, "-c", INTERRUPTED_IMPORT, module, "run", "--dir", tmp_path],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert one_line_error(result, 130) == "evolve: SIGINT: interrupted"


@pytest.mark.parametrize("value", ["-1e9", "-2.5E-3", "-.5", "-inf", "-7"])
def test_negative_numbers_are_values_of_numeric_flags(value):
    from evolve.cli.parser import parser

    assert parser().parse_args(["run", "--target", value]).target == float(value)


def test_a_negative_target_runs(tmp_path):
    result = run_cli("run", *TINY, "--target", "-1e9", "--name", "neg", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("solved") and "(target -1e+09)" in result.stdout


@pytest.mark.parametrize(
    "mode, expected",
    [
        ("shape", "returned an observation shaped (3,); its space is Box("),
        ("text", "returned an observation array(['a', 'b'], dtype='<U1') (ndarray), not an array"),
        ("vector_reward", "returned a reward array([1., 1.]) (ndarray), not a scalar real number"),
        ("text_reward", "returned a reward '1' (str), not a scalar real number"),
        ("huge_int_reward", "returned a reward 1000"),
    ],
)
def test_an_env_returning_unusable_values_fails_the_run_naming_env_and_value(
    tmp_path, mode, expected
):
    bad = {"env.id": "fake_envs:BadValues-v0", "env.kwargs.mode": mode, "evaluation.workers": 1}
    config = evolve.make_config(None, {**TINY_RUN, **bad})
    with pytest.raises(evolve.RunFailure) as failed:
        evolve.run(config, name="bad", directory=tmp_path)
    line = str(failed.value)
    assert "\n" not in line and line.startswith("environment fake_envs:BadValues-v0 returned"), line
    assert expected in line


def test_an_env_returning_unusable_values_is_exit_1_naming_env_and_value(tmp_path):
    env = ["--env", "fake_envs:BadValues-v0", "--set", "env.kwargs.mode='shape'"]
    result = run_cli("run", *env, *TINY, "--workers", "1", "--name", "bad", cwd=tmp_path)
    line = one_line_error(result, code=1)
    assert line.startswith("evolve: error: environment fake_envs:BadValues-v0 returned"), line
    assert "returned an observation shaped (3,); its space is Box(" in line


def test_the_final_line_gives_the_latest_heldout_return_even_from_an_earlier_generation(tmp_path):
    args = ["--generations", "12", "--pop-size", "6", "--episodes", "1", "--target", "inf"]
    result = run_cli("run", *args, "--name", "e12", "--backend", "serial", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    rows = (tmp_path / "populations" / "e12" / "history.csv").read_text().splitlines()
    held = {int(r.split(",")[0]): r.split(",")[-1] for r in rows[1:] if r.split(",")[-1]}
    assert list(held) == [9]  # run.eval_every = 10: generation 9 only, not the last (11)
    assert f"last held-out {float(held[9]):.2f} at generation 9 (target inf)" in result.stdout
