"""NEAT through the CLI: it solves CartPole, takes standard neat-python files, refuses bad keys."""

import json
from pathlib import Path

import pytest
from helpers import config_from_flags, one_line_error, run_cli

import evolve

INI = Path(__file__).parent / "data" / "neat-single-pole.ini"


@pytest.mark.slow
def test_neat_solves_cartpole_and_its_champion_passes_100_held_out_episodes(tmp_path):
    result = run_cli(
        "run", "--algo", "neat", "--seed", "0", "--name", "n", cwd=tmp_path, timeout=300
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("solved: CartPole-v1 with neat")
    run_dir = tmp_path / "populations" / "n"
    header = (run_dir / "history.csv").read_text().splitlines()[0]
    assert header.endswith(",eval_return,species")
    assert (run_dir / "species.csv").read_text().startswith("generation,species,size\n")
    exported = json.loads((run_dir / "champion-network.json").read_text())
    assert exported["network_type"] == "feedforward" and exported["nodes"]
    assert "created_timestamp" not in exported["metadata"]
    evaluated = run_cli("evaluate", "n", "--episodes", "100", "--seed", "1", "--json", cwd=tmp_path)
    assert evaluated.returncode == 0, evaluated.stderr
    report = json.loads(evaluated.stdout)
    assert report["episodes"] == 100 and report["solved"] and report["mean"] >= 475


def test_a_standard_neat_python_file_runs_unchanged(tmp_path):
    config = config_from_flags(
        "--algo",
        "neat",
        "--neat-config",
        str(INI),
        "--generations",
        "2",
        "--episodes",
        "2",
        "--target",
        "inf",
        "--set",
        "run.eval_episodes=3",
    )
    run = evolve.run(config, name="ini", directory=tmp_path / "populations")
    text = (run.path / "config.toml").read_text()
    assert "pop_size = 50" in text and 'activation_default = "sigmoid"' in text
    assert "outputs = 1" in text and 'config_file = ""' in text  # resolved: resume needs no file
    assert evolve.resume(run, generations=3).outcome.generations == 3


@pytest.mark.parametrize(
    "args, expected",
    [
        (
            ["--set", "neat.conn_add_prob=7.5"],
            "--set neat.conn_add_prob=7.5: neat.conn_add_prob = 7.5",
        ),
        (["--set", "neat.pop_size=-5"], "neat.pop_size = -5"),
        (["--set", "neat.conn_add_rate=0.5"], "neat.conn_add_rate = 0.5: unknown key"),
        (
            ["--set", "neat.feed_forward=false"],
            "recurrent NEAT genomes (feed_forward = False) are not supported",
        ),
        (["--set", "neat.outputs=3"], "neat.outputs = 3: the env CartPole-v1 needs 2 or 1"),
    ],
)
def test_bad_neat_keys_are_one_line_and_exit_2(tmp_path, args, expected):
    assert expected in one_line_error(run_cli("run", "--algo", "neat", *args, cwd=tmp_path))


def test_bad_neat_file_names_the_file_and_key(tmp_path):
    bad = tmp_path / "bad.ini"
    bad.write_text(INI.read_text().replace("num_outputs             = 1", "num_outputs = 3"))
    line = one_line_error(run_cli("run", "--algo", "neat", "--neat-config", str(bad), cwd=tmp_path))
    assert "bad.ini: [DefaultGenome] num_outputs = 3" in line
    line = one_line_error(run_cli("run", "--neat-config", str(INI), cwd=tmp_path))
    assert "only used with --algo neat" in line
