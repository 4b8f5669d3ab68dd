"""evolve's own classic-control dynamics against gymnasium's envs: bit for bit, step by step."""

import gymnasium as gym
import numpy as np
import pytest
from helpers import setup_for

from evolve import envs
from evolve.envs.dynamics import DYNAMICS, dynamics_for
from evolve.envs.dynamics.base import pow2
from evolve.envs.lockstep import SubEnvLoop, open_lockstep, stepping
from evolve.evaluation import Evaluator

# (env id, kwargs, time limit): every env, its keyword arguments, shortened and default limits.
VARIANTS = [
    ("CartPole-v1", {}, 500),
    ("CartPole-v1", {"sutton_barto_reward": True}, 500),
    ("CartPole-v0", {}, 200),
    ("Acrobot-v1", {}, 500),
    ("Acrobot-v1", {}, 37),
    ("MountainCar-v0", {}, 200),
    ("MountainCar-v0", {"goal_velocity": 0.01}, 300),
    ("MountainCarContinuous-v0", {}, 999),
    ("MountainCarContinuous-v0", {"goal_velocity": 0.07}, 400),
    ("Pendulum-v1", {}, 200),
    ("Pendulum-v1", {"g": 9.81}, 120),
    ("Pendulum-v1", {"g": 3}, 50),
]
ACTION_STYLES = ["random", "extreme", "constant", "alternate", "swing"]


def actions_for(space, style, n, step, rng, obs):
    """One action per slot: random, at and beyond the bounds, held, switching every step, or
    pushing along the last observation's velocity (which gets the mountain cars to the goal)."""
    swing = obs[:, -1] >= 0
    if isinstance(space, gym.spaces.Discrete):
        choices = {
            "swing": np.where(swing, space.n - 1, 0),
            "random": rng.integers(0, space.n, size=n),
            "extreme": np.where(rng.random(n) < 0.5, 0, space.n - 1),
            "constant": np.arange(n) % space.n,
            "alternate": (np.arange(n) + step) % space.n,
        }
        return choices[style].astype(np.int64)
    low, high = float(space.low[0]), float(space.high[0])
    width = high - low
    choices = {
        "swing": np.where(swing, high, low) * rng.uniform(0.5, 1.5, size=n),
        "random": rng.uniform(low - width, high + width, size=n),
        "extreme": rng.choice([low, high, 2 * low, 2 * high, 1e30, -1e30, 0.0, -0.0], size=n),
        "constant": np.linspace(low - 0.1, high + 0.1, n),
        "alternate": np.where((np.arange(n) + step) % 2 == 0, low, high) * 1.0001,
    }
    return choices[style].astype(np.float32).reshape(n, 1)


def bits(x):
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64)).view(np.int64)


@pytest.mark.parametrize("env_id, kwargs, limit", VARIANTS)
@pytest.mark.parametrize("style", ACTION_STYLES)
def test_dynamics_are_bit_identical_to_gymnasium(env_id, kwargs, limit, style):
    info = envs.describe(env_id, kwargs)
    dynamics_cls, _ = dynamics_for(info)
    assert dynamics_cls is not None
    ours = dynamics_cls(info, limit)
    n = 160 if style == "random" else 24  # many slots: rare last-bit cases show up
    seeds = [7 * i + 1 for i in range(n - 4)] + [1, 1, 2**31 - 1, 0]  # repeats share a start
    theirs = [envs.make(info, limit) for _ in range(n)]
    starts = [env.reset(seed=s)[0] for env, s in zip(theirs, seeds, strict=True)]
    obs = ours.reset(seeds)
    assert obs.dtype == np.float32 and np.array_equal(bits(obs), bits(starts))
    live = np.arange(n)
    rng = np.random.default_rng(len(env_id) + limit)
    step = terminations = 0
    while live.size:
        actions = actions_for(info.action_space, style, live.size, step, rng, obs)
        obs, rewards, done = ours.step(actions)
        step += 1
        expected = [
            theirs[i].step(a.item() if a.ndim == 0 else a)
            for i, a in zip(live, actions, strict=True)
        ]
        assert np.array_equal(bits(obs), bits([e[0] for e in expected])), f"step {step}"
        assert np.array_equal(bits(rewards), bits([e[1] for e in expected])), f"step {step}"
        assert done.tolist() == [e[2] or e[3] for e in expected], f"step {step}"
        states = [np.asarray(theirs[i].unwrapped.state, dtype=np.float64) for i in live]
        assert np.array_equal(bits(ours.state.T), bits(states)), f"step {step}"
        terminations += sum(e[2] for e in expected)
        ours.keep(~done)
        live, obs = live[~done], obs[~done]
    assert step <= limit
    if style == "swing" and "MountainCar" in env_id:
        assert terminations > n // 2  # the goal's branches were taken


def test_pow2_is_the_scalar_power_not_the_square():
    # The reason `pow2` exists: a numpy scalar's `** 2` is libm's `pow`, not always `x * x`.
    x = np.random.default_rng(1).standard_normal(50_000) * 10
    scalar = np.array([v**2 for v in x])
    assert np.array_equal(pow2(x), scalar)
    x32 = x.astype(np.float32)
    assert np.array_equal(pow2(x32), np.array([v**2 for v in x32], dtype=np.float32))


@pytest.mark.parametrize("entry_point", sorted(DYNAMICS))
def test_every_dynamics_is_bounded_under_extreme_actions(entry_point):
    env_id = next(s.id for s in gym.registry.values() if s.entry_point == entry_point)
    info = envs.describe(env_id)
    ours = DYNAMICS[entry_point](info, 1000)
    rng = np.random.default_rng(0)
    obs = ours.reset(list(range(200)))
    step = 0
    while len(obs):
        style = ["extreme", "alternate"][step // 50 % 2]
        actions = actions_for(info.action_space, style, len(obs), step, rng, obs)
        obs, rewards, done = ours.step(actions)
        assert np.isfinite(obs).all() and np.isfinite(rewards).all()
        ours.keep(~done)
        obs, step = obs[~done], step + 1


PENDULUM = "gymnasium.envs.classic_control.pendulum:PendulumEnv"
gym.register("EvolveTestPendulum-v0", entry_point=PENDULUM, max_episode_steps=77, kwargs={"g": 5.0})
gym.register("EvolveTestRenderedPendulum-v0", entry_point=PENDULUM, kwargs={"render_mode": None})
gym.register(
    "EvolveTestWrappedPendulum-v0",
    entry_point=PENDULUM,
    additional_wrappers=(gym.wrappers.ClipReward.wrapper_spec(min_reward=-1.0),),
)


def test_registered_variants_with_followed_arguments_get_the_dynamics():
    registered = envs.describe("EvolveTestPendulum-v0")
    assert isinstance(open_lockstep(registered, 77, True), DYNAMICS[PENDULUM])
    assert stepping(registered, True) == "evolve's own lockstep dynamics"
    assert isinstance(open_lockstep(registered, 77, False), SubEnvLoop)
    assert stepping(registered, False) == "a loop of sub-envs (evaluation.vector_env = false)"


@pytest.mark.parametrize(
    "env_id, kwargs, why",
    [
        ("EvolveTestRenderedPendulum-v0", {}, "keyword argument(s) render_mode"),
        ("Pendulum-v1", {"render_mode": None}, "keyword argument(s) render_mode"),
        ("EvolveTestWrappedPendulum-v0", {}, "its spec adds wrappers"),
    ],
)
def test_variants_the_dynamics_do_not_follow_fall_back_to_the_loop_with_a_reason(
    env_id, kwargs, why
):
    info = envs.describe(env_id, kwargs)
    assert isinstance(open_lockstep(info, 200, True), SubEnvLoop)
    assert stepping(info, True).startswith("a loop of sub-envs (") and why in stepping(info, True)


def test_envs_without_dynamics_are_a_loop_without_a_note():
    assert stepping(envs.describe("LunarLander-v3"), True) == "a loop of sub-envs"


@pytest.mark.parametrize(
    "env_id", ["CartPole-v1", "Acrobot-v1", "MountainCarContinuous-v0", "Pendulum-v1"]
)
def test_dynamics_and_the_loop_give_identical_evaluations(env_id):
    results = []
    for vector_env in (True, False):
        setup = setup_for(env_id, vector_env=vector_env)
        rng = np.random.default_rng(3)
        params = rng.normal(size=(10, setup.representation.n_params)).astype(np.float32)
        with Evaluator(setup, "serial", 1, 1) as evaluator:
            results.append(evaluator.evaluate(params, [5, 6, 7]))
    assert np.array_equal(bits(results[0].returns), bits(results[1].returns))
    assert np.array_equal(results[0].lengths, results[1].lengths)
