"""Bounded resources: deadlines the wait calls accept, worker counts, population memory."""

import pytest
from helpers import run_cli


@pytest.mark.parametrize(
    "flags",
    [
        ["--max-episode-steps", "3000000"],  # a derived deadline of 4.5e6 s
        ["--set", "evaluation.chunk_timeout=3e6"],
        ["--set", "evaluation.chunk_timeout=1e300"],
    ],
)
def test_a_deadline_longer_than_a_wait_call_accepts_runs(tmp_path, flags):
    result = run_cli("run", "--generations", "1", "--workers", "1", "--quiet", *flags, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
