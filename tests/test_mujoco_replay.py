"""A MuJoCo env through evolve's evaluation returns what gymnasium itself gives the same policy.

The check behind the ARS benchmark's comparison with a plain numpy ARS (`benchmarks/mujoco_ars.py`):
evolve's linear policies on normalised observations, played by its pool on a loop of single
envs, must score exactly what a hand-written gymnasium loop scores with the same parameters,
filter and reset seeds, so that any difference between the two ARS runs lies elsewhere.
"""

import gymnasium as gym
import numpy as np
import pytest
from helpers import setup_for

from evolve.evaluation import Evaluator, PlayOptions
from evolve.policies.normalization import Moments, ObsStats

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
