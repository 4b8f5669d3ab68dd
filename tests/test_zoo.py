"""The zoo's solved runs: each evaluates to its env's threshold, and replays, from the repository."""

from pathlib import Path

import pytest

import evolve

ZOO = Path(__file__).resolve().parent.parent / "zoo"
RUNS = sorted(p.name for p in ZOO.iterdir() if p.is_dir())


def test_the_zoo_holds_runs():
    assert RUNS, f"no runs in {ZOO}"


@pytest.mark.parametrize("name", RUNS)
def test_a_zoo_run_holds_its_champion_and_no_checkpoints(name):
    files = sorted(p.name for p in (ZOO / name).iterdir())
    assert files == ["champion.evolve", "config.toml", "history.csv"]


@pytest.mark.parametrize("name", RUNS)
def test_a_zoo_run_is_solved_on_fresh_episodes(name):
    result = evolve.evaluate(ZOO / name, episodes=20, seed=1)
    assert result["solved"], result
