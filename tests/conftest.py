import os
import sys
from pathlib import Path

import pytest
from hypothesis import settings

from evolve.core.registry import ALGORITHMS

settings.register_profile("ci", derandomize=True)  # CI explores the same examples every run
if os.environ.get("CI"):
    settings.load_profile("ci")

TESTS = Path(__file__).parent
collect_ignore = ["data"]  # saved runs and the script that made them, not tests
sys.path.insert(0, str(TESTS))  # for fake_envs


@pytest.fixture(params=sorted(ALGORITHMS))
def algorithm_name(request):
    """Every registered algorithm: contract tests run once per entry of the registry."""
    return request.param
