"""PPO: its loss's gradient, GAE, the clip, validation, preset overrides, rollout ends, resume."""

import numpy as np
import pytest
from helpers import TINY, one_line_error, outcome, run_cli, usage_error

import evolve
from evolve import compare as comparison
from evolve import config
from evolve.algorithms import gradients
from evolve.algorithms.ppo import objective
from evolve.envs import describe
from evolve.envs.lockstep import open_lockstep
from evolve.evaluation.rollout import play
from evolve.policies.heads import BinaryHead, BoxHead, CategoricalHead
from evolve.policies.mlp import MLPActor, MLPLayout

OBS_DIM = 3


def problem(head_name, clip_vf, seed=0, n=24):
    """A PPO loss on random networks and a random minibatch, ratios spread across the clip."""
    rng = np.random.default_rng(seed)
    if head_name == "binary":
        head = BinaryHead()
    elif head_name == "categorical":
        head = CategoricalHead(3, start=1)
    else:
        head = BoxHead(np.array([-1.0, 0.0]), np.array([1.0, 2.0]), std=1.0)
    actor = MLPLayout((OBS_DIM, 5, head.n_outputs), "tanh", head)
    critic = gradients.value_layout(OBS_DIM, (4,), "tanh")
    k = head.n_outputs if isinstance(head, BoxHead) else 0
    shape = objective.Parameters(actor, critic, k)
    theta = rng.normal(scale=0.7, size=shape.size)
    obs = rng.normal(size=(n, OBS_DIM))
    a, log_std, _ = shape.split(theta)
    z = gradients.forward(actor, a, obs).z
    if isinstance(head, BoxHead):
        actions = z + np.exp(log_std) * rng.normal(size=z.shape)
    else:
        actions = head.start + rng.integers(0, head.n_outputs if head.n_outputs > 1 else 2, n)
    log_prob = gradients.head_log_prob(head, z, actions, log_std)
    # old log-probabilities put the ratios inside and outside [1 - eps, 1 + eps], off its edges
    offsets = rng.choice([-0.6, -0.3, -0.05, 0.05, 0.3, 0.6], size=n)
    values = gradients.forward(critic, shape.split(theta)[2], obs).z[:, 0]
    old_values = values + rng.choice([-0.8, -0.1, 0.1, 0.8], size=n)
    batch = objective.Batch(
        obs, actions, log_prob + offsets, old_values, rng.normal(size=n), rng.normal(size=n)
    )
    c = objective.Coefficients(0.2, 0.5 if clip_vf else 0.0, 0.7, 0.05, True)
    return shape, theta, batch, c


@pytest.mark.parametrize("clip_vf", [False, True])
@pytest.mark.parametrize("head_name", ["binary", "categorical", "box"])
def test_loss_gradient_matches_central_differences(head_name, clip_vf):
    shape, theta, batch, c = problem(head_name, clip_vf)
    gradient, terms = objective.loss_gradient(shape, theta, batch, c)
    assert terms.loss == pytest.approx(objective.loss(shape, theta, batch, c).loss)
    assert 0 < terms.clip_fraction < 1 and terms.entropy != 0 and terms.value_loss > 0
    h = 1e-6
    numeric = np.empty(shape.size)
    for j in range(shape.size):
        step = np.zeros(shape.size)
        step[j] = h
        up = objective.loss(shape, theta + step, batch, c).loss
        down = objective.loss(shape, theta - step, batch, c).loss
        numeric[j] = (up - down) / (2 * h)
    np.testing.assert_allclose(gradient, numeric, rtol=1e-5, atol=1e-8)
    if head_name == "box":  # the log std is in theta, and moves the loss
        log_std = slice(shape.actor.n_params, shape.actor.n_params + shape.n_log_std)
        assert np.abs(gradient[log_std]).min() > 1e-4


def test_gae_terminated_and_truncated_by_hand():
    rewards, values = np.array([1.0, 2.0, 3.0]), np.array([0.5, 1.0, 1.5])
    g, lam = 0.9, 0.5
    # terminated: V after the last step is 0
    d = [1 + g * 1.0 - 0.5, 2 + g * 1.5 - 1.0, 3 + g * 0.0 - 1.5]  # 1.4, 2.35, 1.5
    a2 = d[2]
    a1 = d[1] + g * lam * a2
    a0 = d[0] + g * lam * a1
    advantages, targets = objective.gae(rewards, values, 0.0, g, lam)
    np.testing.assert_allclose(advantages, [a0, a1, a2])
    np.testing.assert_allclose(advantages, [2.76125, 3.025, 1.5])
    np.testing.assert_allclose(targets, advantages + values)
    # truncated: bootstrapped from V(final observation) = 2
    advantages, _ = objective.gae(rewards, values, 2.0, g, lam)
    b2 = 3 + g * 2.0 - 1.5
    b1 = d[1] + g * lam * b2
    np.testing.assert_allclose(advantages, [d[0] + g * lam * b1, b1, b2])
    # lambda 1: the discounted return (with the bootstrap) minus V; lambda 0: the TD errors
    one, _ = objective.gae(rewards, values, 2.0, g, 1.0)
    returns = [1 + g * 2 + g**2 * 3 + g**3 * 2, 2 + g * 3 + g**2 * 2, 3 + g * 2]
    np.testing.assert_allclose(one, np.array(returns) - values)
    zero, _ = objective.gae(rewards, values, 0.0, g, 0.0)
    np.testing.assert_allclose(zero, d)


@pytest.mark.parametrize("advantage", [1.5, -1.5])
@pytest.mark.parametrize("offset", [-0.5, -0.1, 0.1, 0.5])
def test_clip_gradient_is_zero_beyond_the_clip_and_unclipped_inside(advantage, offset):
    shape, theta, batch, _ = problem("categorical", False, seed=3, n=1)
    actor = slice(0, shape.actor.n_params)
    z = gradients.forward(shape.actor, theta[actor], batch.obs).z
    now = gradients.head_log_prob(shape.actor.head, z, batch.actions)
    batch = objective.Batch(
        batch.obs,
        batch.actions,
        now - offset,
        batch.old_values,
        np.array([advantage]),
        batch.returns,
    )
    # the actor's share of the loss alone: no value loss, entropy or normalisation
    c = objective.Coefficients(0.2, 0.0, 0.0, 0.0, False)
    current = objective.loss(shape, theta, batch, c)
    ratio = np.exp(offset)
    gradient, _ = objective.loss_gradient(shape, theta, batch, c)
    run = gradients.forward(shape.actor, theta[actor], batch.obs)
    by_log_prob, _ = gradients.policy_gradient(
        shape.actor, theta[actor], run, batch.actions, np.ones(1), 0.0
    )
    unclipped = -ratio * advantage * by_log_prob  # d(-r A)/dtheta
    clipped_side = (advantage > 0 and ratio > 1.2) or (advantage < 0 and ratio < 0.8)
    assert current.policy_loss == pytest.approx(
        -min(ratio * advantage, np.clip(ratio, 0.8, 1.2) * advantage)
    )
    if clipped_side:
        np.testing.assert_array_equal(gradient[actor], 0.0)
    else:
        np.testing.assert_allclose(gradient[actor], unclipped, rtol=1e-12)


def test_gradient_norm_clip():
    g = np.array([3.0, 4.0])
    np.testing.assert_allclose(np.linalg.norm(objective.clipped_by_norm(g, 1.0)), 1.0, rtol=1e-5)
    np.testing.assert_array_equal(objective.clipped_by_norm(g, 10.0), g)


# --- validation -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "values, expected",
    [
        ({"clip_range": 0.0}, "ppo.clip_range = 0.0: must be > 0.0"),
        ({"clip_range": -0.1}, "ppo.clip_range = -0.1: must be > 0.0"),
        ({"gae_lambda": 1.5}, "ppo.gae_lambda = 1.5: must be <= 1.0"),
        ({"gae_lambda": -0.1}, "ppo.gae_lambda = -0.1: must be >= 0.0"),
        ({"epochs": 0}, "ppo.epochs = 0: must be >= 1"),
        (
            {"minibatch_size": 5000},
            "test.toml: ppo.minibatch_size = 5000: must be at most the steps a generation can "
            "play (evaluation.episodes x env.max_episode_steps = 2 x 100 = 200)",
        ),
        ({"lr_decay": True}, "ppo.lr_decay = true: decays over env steps"),
    ],
)
def test_bad_hyperparameters_name_the_key(values, expected):
    table = {
        "run": {"algorithm": "ppo"},
        "env": {"max_episode_steps": 100},
        "evaluation": {"episodes": 2},
        "ppo": values,
    }
    with pytest.raises(evolve.errors.UsageError) as info:
        sources = config.Sources()
        sources.add_table(table, "test.toml")
        config.resolve(config.build(sources), sources)
    assert expected in str(info.value) and "\n" not in str(info.value)


def test_cli_refuses_zero_epochs(tmp_path):
    result = run_cli("run", "--algo", "ppo", "--set", "ppo.epochs=0", cwd=tmp_path)
    assert "ppo.epochs = 0: must be >= 1" in one_line_error(result)
    assert not (tmp_path / "populations").exists() or not any((tmp_path / "populations").iterdir())


# --- a preset's per-algorithm overrides -------------------------------------------------------


def test_preset_override_tables_apply_only_to_their_algorithm():
    own = evolve.make_config("lunarlander")
    assert (
        own.run.algorithm == "cma-es" and own.policy.hidden == () and own.evaluation.episodes == 3
    )
    assert own.policy.normalize_obs and own.run.max_env_steps == 10_000_000
    ppo = evolve.make_config("lunarlander", {"run.algorithm": "ppo"})
    assert ppo.policy.hidden == (64, 64) and ppo.evaluation.episodes == 16
    assert not ppo.policy.normalize_obs and ppo.run.max_env_steps == 1_000_000
    assert ppo.algorithm.ent_coef == 0.01 and ppo.algorithm.decay_env_steps == 1_000_000
    flags = evolve.make_config(
        "lunarlander", {"run.algorithm": "ppo", "evaluation.episodes": 4, "policy.hidden": [8]}
    )
    assert flags.evaluation.episodes == 4 and flags.policy.hidden == (8,)  # flags win


@pytest.mark.parametrize(
    "table, expected",
    [
        ({"ppo": {"policy": {"hiden": [8]}}}, "test.toml: ppo.policy.hiden = [8]: unknown key"),
        ({"ppo": {"policy": {"hidden": 8}}}, "ppo.policy.hidden = 8: must be a list of integers"),
        ({"nope": {"policy": {"hidden": [8]}}}, "test.toml: [nope.policy]: overrides for no"),
        ({"ppo": {"run": {"algorithm": "ga"}}}, "ppo.run.algorithm: an override cannot choose"),
    ],
)
def test_bad_override_tables_are_named(table, expected):
    message = usage_error(lambda: config.build(_sources(table)))
    assert expected in message


def _sources(table):
    sources = config.Sources()
    sources.add_table(table, "test.toml")
    return sources


# --- how episodes end -------------------------------------------------------------------------


@pytest.mark.parametrize("vector_env", [True, False])
def test_trajectories_say_terminated_or_truncated_with_the_final_observation(vector_env):
    info = describe("CartPole-v1")
    lockstep = open_lockstep(info, 30, vector_env)
    head = BinaryHead()
    layout = MLPLayout((4, 1), "tanh", head)
    pushes = np.zeros((1, layout.n_params), dtype=np.float32)
    pushes[0, -1] = 5.0  # always the first action: falls over within 30 steps
    actor = MLPActor(layout, pushes, sample_key=None)
    (fall,) = play(actor, lockstep, [3], record=True).trajectories
    assert fall.terminated and len(fall.obs) < 30
    assert abs(fall.final_obs[2]) > 0.2095 or abs(fall.final_obs[0]) > 2.4  # past an edge
    (short,) = play(actor, open_lockstep(info, 5, vector_env), [3], record=True).trajectories
    assert not short.terminated and len(short.obs) == 5 and short.final_obs.shape == (4,)
    np.testing.assert_array_equal(short.obs[1:], fall.obs[1:5])  # the same episode, cut short


# --- runs -------------------------------------------------------------------------------------

RUN = {
    **TINY,
    "run.algorithm": "ppo",
    "run.generations": 6,
    "run.target": float("inf"),
    "run.checkpoint_every": 2,
    "run.max_env_steps": 100_000,
    "env.max_episode_steps": 60,
    "evaluation.episodes": 3,
    "ppo.minibatch_size": 16,
    "ppo.epochs": 2,
    "ppo.lr_decay": True,
    "ppo.normalize_reward": True,
    "ppo.ent_coef": 0.01,
    "policy.hidden": [8],
    "policy.normalize_obs": True,
}


@pytest.mark.parametrize("bias", [True, False])
@pytest.mark.parametrize("preset", ["cartpole", "pendulum"])
def test_resume_is_bit_identical_and_workers_do_not_matter(tmp_path, preset, bias):
    run = {**RUN, "policy.bias": bias}
    straight = evolve.run(
        evolve.make_config(preset, {**run, "evaluation.workers": 1}), name="s", directory=tmp_path
    ).path
    half = evolve.make_config(preset, {**run, "run.generations": 3, "evaluation.workers": 2})
    run_dir = evolve.run(half, name="h", directory=tmp_path).path
    evolve.resume(run_dir, generations=6, workers=1, backend="serial")
    assert outcome(run_dir) == outcome(straight)


def test_ppo_learns_cartpole_in_a_few_thousand_steps(tmp_path):
    cfg = evolve.make_config(
        "cartpole", {"run.max_env_steps": 60_000, "run.algorithm": "ppo", "run.eval_every": 2}
    )
    result = evolve.run(cfg, name="learn", directory=tmp_path)
    assert result.outcome.eval_return is not None and result.outcome.eval_return >= 300


def test_compare_runs_ppo_with_the_presets_settings_on_the_budget(tmp_path):
    curves = comparison.run_all(None, None, ["ppo"], 1, 4000, tmp_path, workers=1)
    (curve,) = curves
    assert curve.job.algorithm == "ppo" and len(curve.returns) >= 1
    cfg = config.load_file(tmp_path / curve.job.name / "config.toml")
    assert cfg.run.max_env_steps == 4000 and cfg.algorithm.decay_env_steps == 4000
    assert cfg.policy.hidden == (64, 64) and cfg.algorithm.minibatch_size == 256
