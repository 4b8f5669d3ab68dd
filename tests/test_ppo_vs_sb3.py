"""`benchmarks/ppo_vs_sb3.py` and its SB3 side, without SB3: the imports, the command, the table."""

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from evolve.config.plugins import algorithms

ROOT = Path(__file__).resolve().parents[1]
BENCHMARK = ROOT / "benchmarks" / "ppo_vs_sb3.py"
SB3_SCRIPT = ROOT / "benchmarks" / "support" / "sb3_ppo.py"

needs_ppo = pytest.mark.skipif("ppo" not in algorithms(), reason="the ppo algorithm")


def test_the_sb3_script_imports_nothing_of_evolve():
    # it runs in a scratch venv that has SB3 and not evolve
    tree = ast.parse(SB3_SCRIPT.read_text())
    imported = {
        (node.module if isinstance(node, ast.ImportFrom) else alias.name).split(".")[0]
        for node in ast.walk(tree)
        if isinstance(node, ast.Import | ast.ImportFrom)
        for alias in node.names
    }
    third_party = imported - set(sys.stdlib_module_names)
    assert third_party == {"gymnasium", "numpy", "stable_baselines3", "torch"}


STAND_IN = """#!{python}
import json, sys
if sys.argv[1] == "-c":  # the benchmark's check that stable_baselines3 imports
    sys.exit(0)
with open({record!r}, "w") as f:
    json.dump(sys.argv[1:], f)
print(json.dumps({{"env_steps": 4096, "seconds": 1.5, "cpu_seconds": 1.0, "heldout": 120.0, "episodes": 10}}))
print(json.dumps({{"env_steps": 8192, "seconds": 3.5, "cpu_seconds": 2.5, "heldout": 480.0, "episodes": 2}}))
print(json.dumps({{"env_steps": 8192, "seconds": 3.5, "cpu_seconds": 2.5, "heldout": 480.0, "episodes": 2,
                  "final": True, "solved": True}}))
"""


@needs_ppo
def test_the_sb3_arm_gets_the_presets_hyperparameters_and_its_lines_make_the_table(tmp_path):
    record = tmp_path / "argv.json"
    python = tmp_path / "python"
    python.write_text(STAND_IN.format(python=sys.executable, record=str(record)))
    python.chmod(0o755)
    done = subprocess.run(
        [sys.executable, str(BENCHMARK), "--smoke", "--sb3-python", str(python)],
        capture_output=True,
        text=True,
        cwd=BENCHMARK.parent,
    )
    assert done.returncode == 0, done.stderr
    argv = json.loads(record.read_text())
    assert argv[0] == str(SB3_SCRIPT) and argv[1] == "CartPole-v1"
    options = dict(a.removeprefix("--").split("=", 1) for a in argv[2:])
    assert options["threshold"] == "475.0" and options["steps"] == "512"
    hyper = json.loads(options["hyperparameters"])
    import evolve

    ppo = evolve.make_config("cartpole", {"run.algorithm": "ppo"}).algorithm
    assert hyper["n_epochs"] == ppo.epochs and hyper["gae_lambda"] == ppo.gae_lambda
    assert hyper["learning_rate"] == f"lin_{ppo.learning_rate!r}"  # the preset decays it
    assert not {"n_envs", "n_steps"} & set(hyper)  # SB3's rollout stays the zoo's
    rows = [re.split(r"\s{2,}", line) for line in done.stdout.splitlines()]
    assert ["cartpole seed 0, sb3", "yes", "8,192", "3.5", "2.5", "480.0"] in rows
    assert "curve: 4.096k:120 8.192k:480" in done.stdout


def test_an_sb3_python_that_cannot_import_sb3_is_one_line_and_exit_2(tmp_path):
    done = subprocess.run(
        [sys.executable, str(BENCHMARK), "--smoke", "--sb3-python", sys.executable],
        capture_output=True,
        text=True,
        cwd=BENCHMARK.parent,
    )
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        f"--sb3-python {sys.executable}: cannot import stable_baselines3 "
        "(ModuleNotFoundError: No module named 'stable_baselines3')"
    ]
