"""Bounded resources and waits: deadlines the wait calls accept, worker counts, Ray addresses."""

import http.server
import multiprocessing
import os
import socketserver
import threading
import time
from contextlib import contextmanager

import pytest
from helpers import config_from_flags, one_line_error, run_cli

import evolve
from evolve.core import memory, runner, selected
from evolve.core.memory import GIB
from evolve.envs import describe
from evolve.errors import UsageError
from evolve.evaluation import ray_start
from evolve.evaluation.pool import WorkerPool


@pytest.mark.parametrize(
    "flags",
    [
        ["--max-episode-steps", "3000000"],  # a derived deadline of 4.5e6 s
        ["--set", "evaluation.chunk_timeout=3e6"],
        ["--set", "evaluation.chunk_timeout=1e300"],
    ],
)
def test_a_deadline_longer_than_a_wait_call_accepts_runs(tmp_path, flags):
    config = config_from_flags("--generations", "1", "--workers", "1", *flags)
    assert evolve.run(config, directory=tmp_path).outcome.generations == 1


def _square(x):
    return x * x


def _nothing():
    pass


def test_the_pool_starts_no_more_workers_than_it_has_tasks():
    pool = WorkerPool(50, _nothing)
    try:
        assert multiprocessing.active_children() == []
        assert pool.map(_square, [(1,), (2,), (3,)], deadline=60.0) == [1, 4, 9]
        assert len(multiprocessing.active_children()) == 3
        assert pool.map(_square, [(i,) for i in range(5)], deadline=60.0) == [0, 1, 4, 9, 16]
        assert len(multiprocessing.active_children()) == 5
    finally:
        pool.close()


def test_thousands_of_workers_for_four_individuals_start_four_and_warn(tmp_path, capsys):
    config = config_from_flags("--workers", "3000", "--pop-size", "4", "--generations", "2")
    evolve.run(config, directory=tmp_path)
    assert f"evaluation.workers = 3000 on {os.cpu_count()} cores" in capsys.readouterr().err


class _Server(socketserver.ThreadingTCPServer):
    daemon_threads = True
    allow_reuse_address = True


class _Silent(socketserver.BaseRequestHandler):
    def handle(self):
        time.sleep(5)  # connects, then says nothing


@contextmanager
def serving(handler):
    with _Server(("127.0.0.1", 0), handler) as server:
        threading.Thread(target=server.serve_forever, daemon=True).start()
        try:
            yield server.server_address[1]
        finally:
            server.shutdown()


def test_a_web_server_as_ray_address_is_exit_2_at_once(tmp_path):
    with serving(http.server.SimpleHTTPRequestHandler) as port:
        args = ("--backend", "ray", "--ray-address", f"127.0.0.1:{port}", "--quiet")
        started = time.monotonic()
        result = run_cli("run", *args, cwd=tmp_path, timeout=30)
    line = one_line_error(result)
    assert f"evaluation.ray_address = '127.0.0.1:{port}': not a Ray head node" in line
    assert time.monotonic() - started < 10


def test_a_silent_ray_address_is_refused_within_the_timeout():
    with serving(_Silent) as port:
        started = time.monotonic()
        with pytest.raises(UsageError, match="cannot reach a Ray head node there"):
            ray_start.check_head(f"127.0.0.1:{port}", "127.0.0.1", port, timeout=0.5)
    assert time.monotonic() - started < 3


def test_a_population_that_cannot_fit_is_exit_2_before_any_run_directory(tmp_path):
    huge = ("--set", "policy.hidden=[100000, 100000]")  # 150 policies of 10^10 parameters
    line = one_line_error(run_cli("run", *huge, "--name", "huge", cwd=tmp_path))
    assert "run.algorithm = 'ga': its population and state need about 28,1" in line
    assert "policies of 10,000,700,001 parameters" in line and "GiB of memory available" in line
    assert not (tmp_path / "populations" / "huge").exists()


@pytest.mark.parametrize(
    "overrides",
    [
        {"run.algorithm": "ars", "ars.directions": 10**8},  # 5 parameters, but 2 x 10^9 episodes
        {"run.algorithm": "cma-es", "cma-es.covariance": "full", "policy.hidden": [2000]},
        {"ga.pop_size": 10**7, "policy.hidden": [64]},
    ],
)
def test_the_estimate_counts_candidates_state_and_rollouts(overrides):
    cfg = evolve.make_config(None, overrides)
    info = describe(cfg.env.id)
    memory.check_fits(evolve.make_config(None), info, available=GIB)  # the preset fits in 1 GiB
    with pytest.raises(UsageError, match="more than the 1.0 GiB of memory available"):
        memory.check_fits(cfg, info, available=GIB)


def test_no_more_workers_than_an_evaluation_can_keep_busy():
    cfg = evolve.make_config(None, {"ga.pop_size": 4, "evaluation.workers": 3000})
    setup = selected.setup_for(cfg, describe(cfg.env.id))
    assert runner.useful_workers(cfg, setup) == 5  # 4 candidates (and a center, for some)
    blocks = cfg.replace("run", eval_episodes=100, eval_block=10)
    assert runner.useful_workers(blocks, setup) == 10  # 10 held-out blocks
    assert runner.useful_workers(cfg.replace("evaluation", workers=2), setup) == 2
