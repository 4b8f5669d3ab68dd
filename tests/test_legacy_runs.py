"""Runs saved by the flat-layout code (commit 48d011a) load, evaluate and resume identically.

So does a CMA-ES run of evolve 0.2 (commit 5f64526), made before `cma-es.active` existed.

Identically means bit for bit, which holds only between machines whose numerical kernels agree
(`evolve.core.machine`): `expected.json` lists the machines its numbers were verified on
(`verified_on`). Elsewhere the tests still load, evaluate and resume every run, and skip only the
comparison of the numbers, saying why.
"""

import hashlib
import json
import shutil
from pathlib import Path

import pytest
from helpers import history, signed

import evolve
from evolve.core import machine

LEGACY = Path(__file__).parent / "data" / "legacy-runs"
EXPECTED = json.loads((LEGACY / "expected.json").read_text())
RUNS = sorted(name for name in EXPECTED if name != "verified_on")
KEYS = machine.keys_for("gymnasium.envs.classic_control")  # what these runs' results depend on


def unless_verified_here(verified_on: list[dict] = EXPECTED["verified_on"]) -> None:
    """Skip the bit-identity part where this machine is none of those the numbers hold on."""
    differences = [machine.differences(m, keys=KEYS) for m in verified_on]
    if all(differences):
        closest = min(differences, key=len)
        pytest.skip(f"bit-identity holds on the verified machines only; here {'; '.join(closest)}")


@pytest.fixture
def legacy(tmp_path):
    """A copy of the saved runs (a resume writes into its run directory)."""
    for name in RUNS:
        shutil.copytree(LEGACY / name, tmp_path / name)
    return tmp_path


def as_saved_then(champion: bytes) -> bytes:
    """The champion file as the flat-layout code wrote it: without the machine record."""
    line, _, payload = champion.partition(b"\n")
    header = json.loads(line)
    del header["sha256"], header["made_on"]
    return signed(header, payload)


@pytest.mark.parametrize("name", RUNS)
def test_a_legacy_run_loads_and_evaluates_as_before(legacy, name):
    run = evolve.load_run(legacy / name)
    assert run.config.run.algorithm == name.split("-")[0] and len(run.history["generation"]) == 2
    result = evolve.evaluate(run, episodes=10)
    assert set(result) == set(EXPECTED[name]["evaluate"]) and result["episodes"] == 10
    unless_verified_here()
    assert result == EXPECTED[name]["evaluate"] | {"policy": f"champion of {name}"}


@pytest.mark.parametrize("name", RUNS)
def test_a_legacy_run_resumes_to_the_same_history_and_champion(legacy, name):
    evolve.resume(legacy / name, generations=4)
    resumed = history(legacy / name)
    assert resumed[0] == EXPECTED[name]["resumed_history"][0] and len(resumed) == 5
    assert resumed[1:3] == EXPECTED[name]["resumed_history"][1:3]  # the saved generations
    unless_verified_here()
    assert resumed == EXPECTED[name]["resumed_history"]
    champion = as_saved_then((legacy / name / "champion.evolve").read_bytes())
    assert hashlib.sha256(champion).hexdigest() == EXPECTED[name]["resumed_champion_sha256"]


SAVED_0_2 = Path(__file__).parent / "data" / "runs-0.2"  # made by evolve 0.2 (its README)


def test_a_cma_es_run_made_before_active_existed_resumes_as_it_was_made(tmp_path):
    expected = json.loads((SAVED_0_2 / "expected.json").read_text())
    run_dir = shutil.copytree(SAVED_0_2 / "cma-es-cartpole", tmp_path / "cma-es-cartpole")
    assert "active" not in (run_dir / "config.toml").read_text()
    assert evolve.load_run(run_dir).config.algorithm.active is False
    evolve.resume(run_dir, generations=4)
    assert "active = false" in (run_dir / "config.toml").read_text()
    resumed, saved = history(run_dir), expected["cma-es-cartpole"]["resumed_history"]
    assert resumed[:3] == saved[:3] and len(resumed) == 5  # the header and the saved generations
    unless_verified_here(expected["verified_on"])
    assert resumed == saved
