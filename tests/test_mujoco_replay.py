"""MuJoCo envs: evolve's evaluation returns what gymnasium gives, and replays render headless.

The check behind the ARS benchmark's comparison with a plain numpy ARS (`benchmarks/mujoco_ars.py`):
evolve's linear policies on normalised observations, played by its pool on a loop of single
envs, must score exactly what a hand-written gymnasium loop scores with the same parameters,
filter and reset seeds, so that any difference between the two ARS runs lies elsewhere.
"""

import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from helpers import config_from_flags, one_line_error, run_cli, setup_for

import evolve
from evolve.evaluation import Evaluator, PlayOptions
from evolve.policies.normalization import Moments, ObsStats
from evolve.viz import headless

pytest.importorskip("mujoco")

STEPS = 60


def by_hand(env, params, obs_filter, seed):
    """The return of z @ W + b clipped to the bounds, z the float64 observation filtered."""
    n_obs, n_act = env.observation_space.shape[0], env.action_space.shape[0]
    w, b = params[: n_obs * n_act].reshape(n_obs, n_act), params[n_obs * n_act :]
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        z = obs_filter(obs[None])[0]  # float64 through the filter, then float32
        action = np.clip(z @ w + b, env.action_space.low, env.action_space.high)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        done = terminated or truncated
    return total


@pytest.mark.parametrize("env_id", ["HalfCheetah-v5", "Hopper-v5"])
def test_evolves_returns_are_gymnasiums_for_a_normalised_linear_policy(env_id):
    setup = setup_for(env_id, hidden=(), max_episode_steps=STEPS, box_actions="clip")
    info, vectors = setup.info, setup.representation
    rng = np.random.default_rng(3)
    stats = ObsStats.empty(info.obs_dim)
    seen = rng.normal(0.5, 2.0, size=(50, info.obs_dim))
    stats.add(Moments(np.array([50]), seen.mean(axis=0)[None], seen.var(axis=0)[None] * 50))
    obs_filter = stats.filter(0.0)
    params = rng.normal(0.0, 0.3, size=(5, vectors.n_params)).astype(np.float32)
    seeds = [[7], [7], [8], [9], [10]]
    with Evaluator(setup, "process", 2, 2) as evaluator:
        result = evaluator.evaluate(params, np.array(seeds), PlayOptions(obs_filter=obs_filter))
    env = gym.make(env_id, max_episode_steps=STEPS)
    expected = [by_hand(env, p, obs_filter, s[0]) for p, s in zip(params, seeds, strict=True)]
    assert result.returns.ravel().tolist() == expected


@pytest.fixture(scope="module")
def hopper(tmp_path_factory):
    """A populations folder with `hop`, a one-generation Hopper-v5 run of 20-step episodes."""
    root = tmp_path_factory.mktemp("hopper")
    config = config_from_flags("hopper", "--generations", "1", "--max-episode-steps", "20")
    evolve.run(config, name="hop", directory=root / "populations")
    return root


def headless_env(**more):
    """The CLI's environment without a display or a `MUJOCO_GL`, plus `more`."""
    env = {
        k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")
    }
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).parent), env.get("PYTHONPATH", "")])
    return {**env, **more}


def test_a_mujoco_replay_without_a_display_picks_a_headless_backend(hopper):
    if all(headless._try(backend)[0] for backend in headless.HEADLESS):
        pytest.skip("neither EGL nor OSMesa makes an OpenGL context on this machine")
    result = run_cli("replay", "hop", "--out", "hop.gif", cwd=hopper, env=headless_env())
    assert result.returncode == 0, result.stderr
    assert result.stderr == "" and "21 frames" in result.stdout
    assert (hopper / "hop.gif").read_bytes().startswith(b"GIF89a")


@pytest.mark.parametrize("backend", headless.BACKENDS)
def test_a_users_mujoco_gl_that_cannot_render_is_one_line_and_kept(hopper, backend):
    if backend != "glfw" and headless._try(backend)[0] == 0:
        pytest.skip(f"{backend} makes an OpenGL context on this machine")
    env = headless_env(MUJOCO_GL=backend)  # GLFW cannot without a display
    line = one_line_error(run_cli("replay", "hop", "--out", "x.gif", cwd=hopper, env=env))
    assert line.startswith(f"evolve: error: MUJOCO_GL={backend} cannot render Hopper-v5 here (")
    assert line.endswith("or unset MUJOCO_GL for evolve to choose")
    assert not (hopper / "x.gif").exists()
