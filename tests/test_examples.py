"""Every example in examples/ runs, with a tiny budget, in a temporary directory."""

import importlib.util
import json
import sys
from pathlib import Path

import pytest

import evolve
from evolve.core.registry import ALGORITHMS

EXAMPLES = Path(__file__).parent.parent / "examples"
TINY = {"run.generations": 2, "evaluation.episodes": 2, "run.eval_episodes": 3}


@pytest.fixture
def example(monkeypatch, tmp_path):
    """Import an example by its file name, as the module gymnasium would import (`custom_env`)."""
    monkeypatch.chdir(tmp_path)

    def load(name):
        spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        monkeypatch.setitem(sys.modules, name, module)
        spec.loader.exec_module(module)
        return module

    return load


def test_the_quickstart_runs_evaluates_and_plots(example, tmp_path):
    run = example("quickstart").main(tmp_path / "populations", {**TINY, "ga.pop_size": 10})
    assert run.outcome.generations == 2
    assert (tmp_path / "plots" / f"{run.path.name}.png").is_file()


def test_a_custom_env_registered_by_its_module_is_evolved(example, tmp_path):
    run = example("custom_env").main(tmp_path, {**TINY, "ga.pop_size": 10})
    assert run.config.env.id == "custom_env:Corridor-v0"
    assert run.history["best"][-1] >= -200  # an episode lasts at most 200 steps of reward -1


def test_a_custom_algorithm_is_registered_keeps_its_contract_and_runs(example, tmp_path):
    module = example("custom_algorithm")
    try:
        run = module.main(tmp_path, {**TINY, "hill.pop_size": 4})
        assert run.config.run.algorithm == "hill" and run.outcome.generations == 2
        evolve.check_algorithm(module.HillClimber, directory=tmp_path / "check")
    finally:
        ALGORITHMS.unregister("hill")


def test_a_champion_plays_in_a_plain_gymnasium_loop(example, tmp_path):
    returns = example("deploy_champion").main(tmp_path, {**TINY, "ga.pop_size": 10})
    assert len(returns) == 5 and all(1 <= r <= 500 for r in returns)


def test_the_notebook_runs_cell_by_cell(tmp_path, monkeypatch):
    """Its code cells, in order, in one namespace; the budget set after its `parameters` cell."""
    monkeypatch.chdir(tmp_path)
    notebook = json.loads((EXAMPLES / "quickstart.ipynb").read_text())
    namespace: dict = {}
    for cell in notebook["cells"]:
        if cell["cell_type"] != "code":
            continue
        exec(compile("".join(cell["source"]), "quickstart.ipynb", "exec"), namespace)
        if "parameters" in cell["metadata"].get("tags", []):
            namespace.update(generations=2, directory=str(tmp_path / "populations"))
    assert namespace["run"].outcome.generations == 2 and len(namespace["bests"]) == 2
