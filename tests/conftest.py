import json
import os
import shutil
import sys
from pathlib import Path

import pytest
from hypothesis import settings

from evolve.config.sections import playable_starts
from evolve.core.registry import ALGORITHMS

settings.register_profile("ci", derandomize=True)  # CI explores the same examples every run
if os.environ.get("CI"):
    settings.load_profile("ci")

TESTS = Path(__file__).parent
collect_ignore = ["data"]  # saved runs and the script that made them, not tests
sys.path.insert(0, str(TESTS))  # for fake_envs


@pytest.fixture(
    params=[(name, s) for name in sorted(ALGORITHMS) for s in playable_starts(ALGORITHMS[name])],
    ids="-".join,
)
def algorithm_and_starts(request):
    """Every registered algorithm with each `evaluation.starts` it can play: contract tests run
    once per entry of the registry and start setting."""
    return request.param


@pytest.fixture(scope="session")
def made_runs(tmp_path_factory):
    """`made_runs(overrides, name, directory)`: a copy in `directory` of the finished run of
    `make_config(None, overrides)` named `name`, made in-process once per session."""
    import evolve

    home = tmp_path_factory.mktemp("made-runs")
    made = {}

    def copy(overrides, name, directory):
        key = json.dumps([overrides, name], sort_keys=True)
        if key not in made:
            config = evolve.make_config(None, overrides)
            made[key] = evolve.run(config, name=name, directory=home / str(len(made))).path
        target = Path(directory) / name
        shutil.copytree(made[key], target, symlinks=True)
        return target

    return copy
