"""The training-only reward floor: what the algorithm learns from changes, the env's returns stay."""

import numpy as np
import pytest
from helpers import setup_for, told_run, usage_error

import evolve
from evolve.envs.lockstep import open_lockstep
from evolve.evaluation import Evaluator, PlayOptions
from evolve.evaluation.rollout import play

FLOOR = -1.0  # Pendulum's rewards lie in [-16.3, 0]: most of them are below it


def pendulum_play(**options):
    """Three random MLPs on Pendulum-v1, two episodes each, 30 steps, recorded."""
    setup = setup_for("Pendulum-v1", max_episode_steps=30)
    params = np.random.default_rng(0).normal(0.0, 1.0, (3, setup.representation.n_params))
    actor = setup.representation.actor(params.astype(np.float32))
    return play(actor, open_lockstep(setup.info, 30, True), [5, 6], record=True, **options)


def test_the_floor_raises_each_reward_learned_and_leaves_the_returns():
    plain, floored = pendulum_play(), pendulum_play(reward_floor=FLOOR)
    assert plain.learned_returns is None
    assert np.array_equal(floored.returns, plain.returns)  # the env's own
    sums = [np.maximum(t.rewards, FLOOR).sum() for t in plain.trajectories]
    expected = np.array(sums).reshape(3, 2)
    assert floored.learned_returns is not None
    assert np.array_equal(floored.learned_returns, expected)
    assert (floored.learned_returns >= floored.returns).all()
    assert (floored.learned_returns > floored.returns).any()


def test_recorded_episodes_carry_the_floored_rewards_policy_gradients_learn_from():
    plain, floored = pendulum_play(), pendulum_play(reward_floor=FLOOR)
    for before, after in zip(plain.trajectories, floored.trajectories, strict=True):
        assert np.array_equal(after.rewards, np.maximum(before.rewards, FLOOR))
        assert np.array_equal(after.obs, before.obs)


def test_the_evaluator_averages_the_floored_returns_over_chunks_and_workers():
    setup = setup_for("Pendulum-v1", max_episode_steps=30)
    params = np.random.default_rng(1).normal(0.0, 1.0, (5, setup.representation.n_params))
    options = PlayOptions(reward_floor=FLOOR)
    results = []
    for backend, workers in (("serial", 1), ("process", 2)):
        with Evaluator(setup, backend, workers, 2) as evaluator:
            results.append(evaluator.evaluate(params, [3, 4], options))
    serial, pooled = results
    assert serial.learned is not None and pooled.learned is not None
    assert np.array_equal(serial.learned, pooled.learned)
    assert np.array_equal(serial.fitness, pooled.fitness)
    assert (serial.learned > serial.fitness).all()


def test_the_algorithm_learns_the_floored_and_shifted_fitness_the_history_keeps_the_envs(tmp_path):
    overrides = {
        "recorder.pop_size": 4,
        "env.id": "Pendulum-v1",
        "env.max_episode_steps": 20,
        "run.generations": 2,
        "run.target": float("inf"),
        "evaluation.episodes": 2,
        "evaluation.reward_floor": FLOOR,
        "evaluation.reward_shift": 0.5,
        "evaluation.backend": "serial",
    }
    told, run = told_run(overrides, tmp_path)
    learned, evaluation = told[0]
    assert evaluation.learned is not None
    assert np.array_equal(learned, evaluation.learned - 0.5 * evaluation.lengths.mean(axis=1))
    assert run.history["best"][0] == evaluation.fitness.max() < learned.max() + 0.5 * 20


@pytest.mark.parametrize("value", ["inf", "nan", "'low'"])
def test_a_bad_floor_is_one_line_naming_the_key(value):
    message = usage_error(evolve.make_config, None, {"evaluation.reward_floor": value})
    assert "evaluation.reward_floor" in message
