import os
import subprocess
import sys
from pathlib import Path

import pytest

from evolve.algorithms import ALGORITHMS

TESTS = Path(__file__).parent
sys.path.insert(0, str(TESTS))  # for fake_envs


@pytest.fixture(params=sorted(ALGORITHMS))
def algorithm_name(request):
    """Every registered algorithm: contract tests run once per entry of the registry."""
    return request.param


def run_cli(*args, cwd, timeout=120, **kwargs):
    """Run the `evolve` CLI in a subprocess, with the test envs importable."""
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])
    )
    return subprocess.run(
        [sys.executable, "-m", "evolve", *map(str, args)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        **kwargs,
    )
