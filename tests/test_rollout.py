import itertools

import fake_envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from helpers import setup_for

from evolve import envs
from evolve.envs.dynamics import CartPoleDynamics
from evolve.envs.lockstep import SubEnvLoop, open_lockstep
from evolve.errors import EnvFault
from evolve.evaluation import Evaluator
from evolve.evaluation.chunks import chunk_bounds
from evolve.evaluation.rollout import play
from evolve.policies.mlp import MLPActor

SEEDS = [101, 202, 303]


def population(setup, n, seed=0, scale=1.0):
    rng = np.random.default_rng(seed)
    return (scale * rng.normal(size=(n, setup.representation.n_params))).astype(np.float32)


def reference_returns(setup, params, seeds):
    """One env at a time, one step at a time, through plain gymnasium."""
    layout = setup.representation.layout
    returns = np.zeros((len(params), len(seeds)))
    lengths = np.zeros((len(params), len(seeds)), dtype=np.int64)
    for p, flat in enumerate(params):
        actor = MLPActor(layout, flat[None])
        for e, seed in enumerate(seeds):
            env = gym.make(setup.info.id, max_episode_steps=setup.max_episode_steps)
            obs, _ = env.reset(seed=seed)
            done = False
            while not done:
                action = actor.act(obs[None, None].astype(np.float32), 0)[0][0, 0]
                action = int(action) if action.ndim == 0 else action
                obs, reward, terminated, truncated, _ = env.step(action)
                returns[p, e] += reward
                lengths[p, e] += 1
                done = terminated or truncated
    return returns, lengths


@pytest.mark.parametrize(
    "env_id, vector_env",
    [
        ("CartPole-v1", True),
        ("CartPole-v1", False),
        ("Acrobot-v1", False),
        ("MountainCar-v0", False),
    ],
)
def test_lockstep_equals_one_env_at_a_time_for_discrete_envs(env_id, vector_env):
    setup = setup_for(env_id, vector_env=vector_env)
    params = population(setup, 12)
    expected, lengths = reference_returns(setup, params, SEEDS)
    with Evaluator(setup, "serial", 1, 1) as evaluator:
        result = evaluator.evaluate(params, SEEDS)
    assert np.array_equal(result.returns, expected)
    assert np.array_equal(result.lengths, lengths)
    assert result.env_steps == lengths.sum()
    np.testing.assert_array_equal(result.fitness, expected.mean(axis=1))


def test_lockstep_matches_reference_for_box_actions():
    # Box actions are continuous: BLAS may round a single-row product differently from the
    # E-row product of the lockstep pass, so returns agree to float32 precision, not bit for bit.
    setup = setup_for("Pendulum-v1")
    params = population(setup, 6)
    expected, lengths = reference_returns(setup, params, SEEDS)
    with Evaluator(setup, "serial", 1, 1) as evaluator:
        result = evaluator.evaluate(params, SEEDS)
    np.testing.assert_allclose(result.returns, expected, rtol=1e-5)
    assert np.array_equal(result.lengths, lengths)


def test_open_lockstep_uses_evolves_dynamics_unless_told_not_to():
    cartpole, lander = envs.describe("CartPole-v1"), envs.describe("LunarLander-v3")
    assert isinstance(open_lockstep(cartpole, 500, True), CartPoleDynamics)
    assert isinstance(open_lockstep(cartpole, 500, False), SubEnvLoop)
    assert isinstance(open_lockstep(lander, 500, True), SubEnvLoop)


def test_finished_episodes_stop_costing_env_work():
    info = envs.describe("CartPole-v1")
    lockstep = open_lockstep(info, 500, True)
    stepped = []
    original = lockstep.step

    def counting_step(actions):
        stepped.append(len(actions))
        return original(actions)

    lockstep.step = counting_step
    setup = setup_for("CartPole-v1")
    episodes = play(MLPActor(setup.representation.layout, population(setup, 20)), lockstep, SEEDS)
    assert sum(stepped) == episodes.lengths.sum()
    assert stepped == sorted(stepped, reverse=True)


def test_every_individual_meets_the_same_episodes():
    setup = setup_for("CartPole-v1")
    params = np.repeat(population(setup, 1), 4, axis=0)
    with Evaluator(setup, "serial", 1, 1) as evaluator:
        result = evaluator.evaluate(params, SEEDS)
    assert (result.returns == result.returns[0]).all()


def test_nan_at_a_late_step_fails_only_that_individual():
    setup = setup_for("fake_envs:NaNLate-v0", hidden=())
    layout = setup.representation.layout
    # weight on obs[1] (last action) and bias: first always acts 0, second always acts 1
    params = np.array([[0.0, 0.0, 5.0], [0.0, 0.0, -5.0]], dtype=np.float32)
    assert layout.n_params == 3
    with Evaluator(setup, "serial", 1, 1) as evaluator:
        result = evaluator.evaluate(params, SEEDS)
    assert result.failed.tolist() == [False, True]
    assert np.isnan(result.fitness[1]) and result.fitness[0] == 20.0
    assert "NaN/inf in the observation at step 12" in result.reasons[1]
    assert result.lengths[1].tolist() == [12, 12, 12]  # stopped at its first NaN, in lockstep


def test_env_exception_becomes_env_fault_from_a_worker():
    setup = setup_for("fake_envs:Raising-v0", hidden=())
    with Evaluator(setup, "process", 2, 1) as evaluator:
        with pytest.raises(EnvFault) as info:
            evaluator.evaluate(population(setup, 4), SEEDS)
    assert info.value.env_id == "fake_envs:Raising-v0"
    assert "RuntimeError: boom in step" in str(info.value)
    assert "Traceback" in info.value.traceback_text


@pytest.mark.parametrize("workers", range(1, 9))
@pytest.mark.parametrize("rounds", range(1, 7))
def test_chunks_cover_the_population_in_shrinking_rounds(workers, rounds):
    for n in range(1, 401):
        bounds = chunk_bounds(n, workers, rounds)
        assert [a for a, _ in bounds] == [0] + [b for _, b in bounds[:-1]] and bounds[-1][1] == n
        sizes = [b - a for a, b in bounds]
        assert len(sizes) == min(n, workers * rounds) and min(sizes) >= 1
        if n >= workers * rounds * (rounds + 1) // 2:  # enough candidates for the weights
            per_round = [sizes[r * workers : (r + 1) * workers] for r in range(rounds)]
            assert all(max(r) - min(r) <= 1 for r in per_round)  # a round is near-equal
            assert all(min(a) >= max(b) - 1 for a, b in itertools.pairwise(per_round))  # shrinking
        else:
            assert max(sizes) - min(sizes) <= 1
    assert chunk_bounds(10, 0, 0) == [(0, 10)]  # no workers or rounds: one piece


def test_an_env_that_remembers_its_past_episodes_is_made_fresh_for_each(tmp_path):
    pytest.importorskip("Box2D")
    info = envs.describe("BipedalWalker-v3")
    assert not info.reusable and envs.describe("LunarLander-v3").reusable
    setup = setup_for("BipedalWalker-v3", hidden=(), max_episode_steps=120)
    params = population(setup, 6, seed=2, scale=0.5)
    seeds = [3, 1, 4]
    lockstep = open_lockstep(setup.info, 120, True)
    # one individual at a time through the same lockstep, in two orders: the same episodes
    forward = [
        play(MLPActor(setup.representation.layout, params[i : i + 1]), lockstep, seeds)
        for i in range(6)
    ]
    backward = [
        play(MLPActor(setup.representation.layout, params[i : i + 1]), lockstep, seeds)
        for i in reversed(range(6))
    ]
    for i in range(6):
        assert np.array_equal(forward[i].returns, backward[5 - i].returns)
    together = play(MLPActor(setup.representation.layout, params), lockstep, seeds).returns
    assert np.array_equal(together, np.concatenate([f.returns for f in forward]))
