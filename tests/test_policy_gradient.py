import json

import numpy as np
import pytest

from evolve.algorithms.optimizers import Adam
from evolve.algorithms.reinforce.gradient import (
    discounted_returns,
    forward,
    log_prob,
    log_prob_gradient,
    normalized_advantages,
)
from evolve.policies.heads import BinaryHead, BoxHead, CategoricalHead
from evolve.policies.mlp import MLPLayout

ACTIVATIONS = ("tanh", "elu", "relu")
HIDDEN = ((), (5,), (4, 3))
OBS_DIM = 3


def make_head(name):
    if name == "binary":
        return BinaryHead()
    if name == "categorical":
        return CategoricalHead(3, start=-1)
    return BoxHead(low=np.array([-2.0, 0.0]), high=np.array([2.0, 1.0]), std=0.7)


HEADS = ("binary", "categorical", "box")


def random_actions(head, z, rng):
    """Actions as the integration records them: env values for discrete heads, u for Box."""
    n = len(z)
    if isinstance(head, BinaryHead):
        return head.start + rng.integers(0, 2, size=n)
    if isinstance(head, CategoricalHead):
        return head.start + rng.integers(0, head.n_outputs, size=n)
    return z + head.std * rng.normal(size=z.shape)


# --- returns and advantages -------------------------------------------------------------------


def test_discounted_returns_hand_worked():
    # G_2 = -50; G_1 = 0 + 0.8 * -50 = -40; G_0 = 10 + 0.8 * -40 = -22
    np.testing.assert_allclose(discounted_returns(np.array([10, 0, -50]), 0.8), [-22, -40, -50])
    np.testing.assert_allclose(discounted_returns(np.array([10.0, 20.0]), 0.8), [26, 20])
    np.testing.assert_allclose(discounted_returns(np.array([1.0, 1.0, 1.0]), 0.5), [1.75, 1.5, 1])
    np.testing.assert_array_equal(discounted_returns(np.array([3.0, 4.0]), 0.0), [3, 4])
    assert discounted_returns(np.array([], dtype=np.float64), 0.9).shape == (0,)
    with pytest.raises(ValueError):
        discounted_returns(np.zeros((2, 2)), 0.9)


def test_normalisation_matches_gerons_two_episode_example():
    # Géron: discount_and_normalize_rewards([[10, 0, -50], [10, 20]], discount_rate=0.8)
    returns = [discounted_returns(np.array(r, dtype=float), 0.8) for r in ([10, 0, -50], [10, 20])]
    advantages = normalized_advantages(returns)
    # all returns [-22, -40, -50, 26, 20]: mean -13.2, population std sqrt(4788.8 / 5)
    mean, std = -13.2, np.sqrt(4788.8 / 5)
    np.testing.assert_allclose(advantages[0], (np.array([-22, -40, -50]) - mean) / std)
    np.testing.assert_allclose(advantages[1], (np.array([26, 20]) - mean) / std)
    np.testing.assert_allclose(advantages[0], [-0.28435071, -0.86597718, -1.18910299], rtol=1e-7)
    np.testing.assert_allclose(advantages[1], [1.26665318, 1.0727777], rtol=1e-7)
    flat = np.concatenate(advantages)
    assert abs(flat.mean()) < 1e-12 and abs(flat.std() - 1) < 1e-12


def test_normalisation_of_identical_returns_is_zero():
    advantages = normalized_advantages([np.full(3, 0.1), np.full(2, 0.1)])
    assert [a.tolist() for a in advantages] == [[0, 0, 0], [0, 0]]
    with pytest.raises(ValueError):
        normalized_advantages([np.array([])])


# --- forward --------------------------------------------------------------------------------


@pytest.mark.parametrize("bias", [True, False], ids=["bias", "no-bias"])
@pytest.mark.parametrize("hidden", HIDDEN)
@pytest.mark.parametrize("activation", ACTIVATIONS)
@pytest.mark.parametrize("head_name", HEADS)
def test_forward_equals_mlp_layout_outputs(head_name, activation, hidden, bias):
    head = make_head(head_name)
    layout = MLPLayout((OBS_DIM, *hidden, head.n_outputs), activation, head, bias)
    rng = np.random.default_rng(1)
    params = rng.normal(size=layout.n_params).astype(np.float32)
    obs = rng.normal(size=(7, OBS_DIM)).astype(np.float32)
    expected = layout.outputs(layout.unflatten(params[None]), obs[None])[0]
    run = forward(layout, params, obs)
    assert run.z.dtype == np.float64 and run.z.shape == (7, head.n_outputs)
    np.testing.assert_allclose(run.z, expected, rtol=1e-5, atol=1e-5)
    assert len(run.inputs) == len(run.pre) == len(layout.sizes) - 1


# --- log-probabilities agree with the heads ---------------------------------------------------


def test_binary_log_prob_is_first_action_probability_like_the_sampler():
    head = BinaryHead(start=2)
    layout = MLPLayout((1, 1), "tanh", head)
    params = np.array([0.0, np.log(0.8 / 0.2)])  # w = 0, b = logit(0.8): p(first) = 0.8
    obs = np.zeros((2, 1))
    lp = log_prob(layout, params, obs, np.array([2, 3]))
    np.testing.assert_allclose(np.exp(lp), [0.8, 0.2])
    z = np.full((1, 20000, 1), params[1], dtype=np.float32)
    counters = (np.zeros((1, 1)), np.arange(20000)[None, :], np.zeros((1, 1), dtype=np.int64))
    sampled = head.sample(z, 5, counters)
    assert abs((sampled == 2).mean() - 0.8) < 0.02
    # Géron's loss, binary cross-entropy with target y = 1 - action index, is -log pi
    y = 1 - np.array([0, 1])
    p = 0.8
    np.testing.assert_allclose(-lp, -(y * np.log(p) + (1 - y) * np.log(1 - p)))


def test_categorical_log_prob_is_log_softmax_at_action_minus_start():
    head = CategoricalHead(3, start=-1)
    layout = MLPLayout((1, 3), "tanh", head)
    params = np.array([0.0, 0.0, 0.0, 1.0, 2.0, 0.5])  # zero weights, biases = logits
    lp = log_prob(layout, params, np.zeros((3, 1)), np.array([-1, 0, 1]))
    p = np.exp([1.0, 2.0, 0.5]) / np.exp([1.0, 2.0, 0.5]).sum()
    np.testing.assert_allclose(np.exp(lp), p)
    with pytest.raises(ValueError):
        log_prob(layout, params, np.zeros((1, 1)), np.array([2]))
    with pytest.raises(ValueError):
        log_prob(layout, params, np.zeros((1, 1)), np.array([0.0]))


def test_box_log_prob_is_gaussian_density_of_pre_squash_sample():
    head = make_head("box")
    layout = MLPLayout((1, 2), "tanh", head)
    params = np.array([0.0, 0.0, 0.3, -0.2])  # z = (0.3, -0.2)
    u = np.array([[1.0, 0.5]])
    density = np.prod(
        np.exp(-((u - [0.3, -0.2]) ** 2) / (2 * 0.7**2)) / (0.7 * np.sqrt(2 * np.pi)), axis=1
    )
    np.testing.assert_allclose(log_prob(layout, params, np.zeros((1, 1)), u), np.log(density))


# --- gradients by finite differences ----------------------------------------------------------


def away_from_kinks(layout, params, obs, margin=1e-3):
    """Drop observations with a hidden pre-activation near 0 (relu's kink, elu's curvature jump)."""
    run = forward(layout, params, obs)
    keep = np.ones(len(obs), dtype=bool)
    for a in run.pre[:-1]:
        keep &= (np.abs(a) > margin).all(axis=1)
    return keep


@pytest.mark.parametrize("bias", [True, False], ids=["bias", "no-bias"])
@pytest.mark.parametrize("hidden", HIDDEN)
@pytest.mark.parametrize("activation", ACTIVATIONS)
@pytest.mark.parametrize("head_name", HEADS)
def test_gradient_matches_central_differences(head_name, activation, hidden, bias):
    head = make_head(head_name)
    layout = MLPLayout((OBS_DIM, *hidden, head.n_outputs), activation, head, bias)
    seed = [HEADS.index(head_name), ACTIVATIONS.index(activation), HIDDEN.index(hidden)]
    rng = np.random.default_rng(seed)
    params = rng.normal(scale=0.8, size=layout.n_params)
    obs = rng.normal(size=(40, OBS_DIM))
    keep = away_from_kinks(layout, params, obs)
    obs = obs[keep]
    assert len(obs) >= 10
    actions = random_actions(head, forward(layout, params, obs).z, rng)
    advantages = rng.normal(size=len(obs))

    def objective(p):
        return np.mean(advantages * log_prob(layout, p, obs, actions))

    gradient = log_prob_gradient(layout, params, obs, actions, advantages)
    assert gradient.shape == (layout.n_params,) and gradient.dtype == np.float64
    h = 1e-6
    numeric = np.empty(layout.n_params)
    for j in range(layout.n_params):
        step = np.zeros(layout.n_params)
        step[j] = h
        numeric[j] = (objective(params + step) - objective(params - step)) / (2 * h)
    relative = np.linalg.norm(gradient - numeric) / (
        np.linalg.norm(gradient) + np.linalg.norm(numeric)
    )
    assert relative < 1e-5
    np.testing.assert_allclose(gradient, numeric, rtol=1e-5, atol=1e-8)


def test_gradient_layout_order_with_a_single_bias():
    # one linear layer, zero weights: only the bias of the single output moves log sigmoid(z)
    layout = MLPLayout((2, 1), "elu", BinaryHead())
    obs = np.array([[1.0, 2.0]])
    g = log_prob_gradient(layout, np.zeros(3), obs, np.array([0]), np.array([1.0]))
    # d log sigmoid(z) / dz = 1 - sigmoid(0) = 0.5; dz/dw = obs, dz/db = 1
    np.testing.assert_allclose(g, [0.5, 1.0, 0.5])


def test_gradient_rejects_bad_shapes():
    layout = MLPLayout((OBS_DIM, 4, 1), "tanh", BinaryHead())
    params = np.zeros(layout.n_params)
    with pytest.raises(ValueError):
        log_prob_gradient(layout, params, np.zeros((2, OBS_DIM)), np.array([0, 1]), np.zeros(3))
    with pytest.raises(ValueError):
        log_prob_gradient(
            layout, params[:-1], np.zeros((2, OBS_DIM)), np.array([0, 1]), np.zeros(2)
        )
    with pytest.raises(ValueError):
        log_prob_gradient(layout, params, np.zeros((2, 5)), np.array([0, 1]), np.zeros(2))


# --- Adam ---------------------------------------------------------------------------------------


def test_adam_two_steps_by_hand():
    adam = Adam(2, lr=0.1)
    assert (adam.beta1, adam.beta2, adam.eps) == (0.9, 0.999, 1e-7)
    g1, g2 = np.array([0.5, -2.0]), np.array([1.0, 1.0])
    p0 = np.array([1.0, -1.0])
    p1 = adam.step(p0, g1)
    # m = 0.1 * g1, v = 0.001 * g1^2; bias-corrected they are g1 and g1^2: a step of lr * sign(g1)
    np.testing.assert_allclose(adam.m, [0.05, -0.2])
    np.testing.assert_allclose(adam.v, [0.00025, 0.004])
    np.testing.assert_allclose(p1, [1 + 0.1 * 0.5 / (0.5 + 1e-7), -1 - 0.1 * 2 / (2 + 1e-7)])
    p2 = adam.step(p1, g2)
    # m = 0.9 * m + 0.1 * g2; v = 0.999 * v + 0.001 * g2^2; corrections 1 - 0.9^2, 1 - 0.999^2
    m2 = np.array([0.045 + 0.1, -0.18 + 0.1])
    v2 = np.array([0.00024975 + 0.001, 0.003996 + 0.001])
    np.testing.assert_allclose(adam.m, m2)
    np.testing.assert_allclose(adam.v, v2)
    expected = p1 + 0.1 * (m2 / 0.19) / (np.sqrt(v2 / 0.001999) + 1e-7)
    np.testing.assert_allclose(p2, expected, rtol=1e-12)
    assert adam.t == 2
    assert p0.tolist() == [1.0, -1.0]  # inputs untouched


def test_adam_ascends():
    adam = Adam(1, lr=0.1)
    x = np.array([0.0])
    for _ in range(300):
        x = adam.step(x, -2 * (x - 3))  # gradient of -(x - 3)^2, maximised at 3
    assert abs(x[0] - 3) < 0.05


def test_adam_state_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    adam = Adam(4, lr=0.02)
    params = rng.normal(size=4)
    for _ in range(3):
        params = adam.step(params, rng.normal(size=4))
    arrays, meta = adam.state()
    np.savez(tmp_path / "adam.npz", **arrays)
    (tmp_path / "adam.json").write_text(json.dumps(meta))
    with np.load(tmp_path / "adam.npz", allow_pickle=False) as saved:
        loaded_arrays = {k: saved[k] for k in saved.files}
    restored = Adam(4)
    restored.restore(loaded_arrays, json.loads((tmp_path / "adam.json").read_text()))
    assert restored.t == 3 and restored.lr == 0.02
    g = rng.normal(size=4)
    assert np.array_equal(restored.step(params, g), adam.step(params, g))
    assert np.array_equal(restored.m, adam.m) and np.array_equal(restored.v, adam.v)
    with pytest.raises(ValueError):
        Adam(5).restore(arrays, meta)


# --- the pieces together ------------------------------------------------------------------------


def test_reinforce_learns_a_one_step_bandit():
    """Reward 1 for the first action: the textbook loop must raise its probability."""
    layout = MLPLayout((2, 5, 1), "elu", BinaryHead())
    rng = np.random.default_rng(0)
    params = rng.normal(scale=0.3, size=layout.n_params)
    adam = Adam(layout.n_params, lr=0.01)
    obs = rng.normal(size=(10, 2))  # 10 one-step episodes per iteration

    def p_first(p):
        return np.exp(log_prob(layout, p, obs, np.zeros(10, dtype=np.int64))).mean()

    before = p_first(params)
    for iteration in range(100):
        z = forward(layout, params, obs).z.astype(np.float32)[None]
        counters = (np.zeros((1, 1)), np.arange(10)[None, :], np.full((1, 1), iteration))
        actions = layout.head.sample(z, 11, counters)[0]
        returns = [discounted_returns(np.array([1.0 - a]), 0.95) for a in actions]
        advantages = np.concatenate(normalized_advantages(returns))
        params = adam.step(params, log_prob_gradient(layout, params, obs, actions, advantages))
    assert before < 0.7 and p_first(params) > 0.95
