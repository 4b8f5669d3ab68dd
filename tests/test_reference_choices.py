"""The settings that make evolve's ARS choices the reference code's, each off by default.

`policy.box_actions = "raw"` has its own tests beside the other heads (`test_policy.py`,
`test_export.py`, `test_determinism.py`).
"""

import numpy as np
import pytest
from helpers import TINY, history

import evolve
from evolve.core import store

ARS = {
    **TINY,
    "run.algorithm": "ars",
    "ars.directions": 4,
    "ars.top_directions": 2,
    "run.generations": 8,
    "run.eval_every": 0,
    "run.target": float("inf"),
}


def run(tmp_path, name, **changes):
    """A tiny ARS run; its history, and the generation of its champion after each generation."""
    champions = []

    def keep(row):
        champions.append(store.load_champion(tmp_path / name)[1]["generation"])

    cfg = evolve.make_config(None, {**ARS, **changes})
    done = evolve.run(cfg, name=name, directory=tmp_path, reporters=[keep])
    return done.history, champions


def test_the_latest_champion_is_each_generations_centre_and_the_best_one_is_not(tmp_path):
    _, best = run(tmp_path, "best")
    _, latest = run(tmp_path, "latest", **{"run.champion": "latest"})
    assert latest == list(range(8))
    assert best != latest  # the same run keeps an older centre at least once


def test_an_uncounted_centre_leaves_learning_as_it_was_and_counts_the_candidates_only(tmp_path):
    counted, _ = run(tmp_path, "counted")
    uncounted, _ = run(tmp_path, "uncounted", **{"evaluation.count_center": False})
    for column in ("best", "mean", "median", "min", "std"):
        assert np.array_equal(counted[column], uncounted[column]), column
    assert uncounted["evaluations"].tolist() == [8 * (g + 1) for g in range(8)]
    assert counted["evaluations"].tolist() == [9 * (g + 1) for g in range(8)]
    assert (np.diff(uncounted["env_steps"]) < np.diff(counted["env_steps"])).all()


def test_a_float64_policy_asks_float64_candidates_and_resumes_exactly(tmp_path):
    f64 = {**ARS, "policy.precision": "float64", "run.checkpoint_every": 2}
    straight = evolve.run(evolve.make_config(None, f64), name="straight", directory=tmp_path)
    half = evolve.make_config(None, {**f64, "run.generations": 4})
    split = evolve.run(half, name="split", directory=tmp_path)
    evolve.resume(split.path, generations=8)
    assert history(split.path) == history(straight.path)
    params = store.load_champion(straight.path)[0]["params"]
    run(tmp_path, "float32")
    rounded = store.load_champion(tmp_path / "float32")[0]["params"]
    assert params.dtype == np.float64 and rounded.dtype == np.float32
    assert not np.array_equal(params, rounded.astype(np.float64))  # not float32 values


DEFAULTS = {
    "run.champion": "best",
    "evaluation.count_center": True,
    "policy.bias": True,
    "policy.precision": "float32",
}


@pytest.mark.parametrize("key", sorted(DEFAULTS))
def test_the_defaults_are_the_runs_of_before(key):
    section, name = key.split(".")
    assert getattr(evolve.make_config(None, ARS).section(section), name) == DEFAULTS[key]
