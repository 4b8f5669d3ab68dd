"""OpenAI-ES, PGPE (with ClipUp) and ARS: their maths on problems with known answers, and the
contract every algorithm keeps (state round trips, determinism, failed candidates)."""

import io
import json
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
from helpers import TINY

import evolve
from evolve.algorithms.antithetic import mirrored
from evolve.algorithms.ars import ARS, ARSSettings, ars_step
from evolve.algorithms.openai_es import OpenAIES, search_gradient
from evolve.algorithms.optimizers import ClipUp
from evolve.algorithms.pgpe import PGPE, clipped_stdev, pgpe_gradients
from evolve.config import Config, load_file
from evolve.core.shaping import centered_ranks
from evolve.errors import UsageError
from evolve.policies import heads
from evolve.policies.initialisers import normalised_columns
from evolve.policies.mlp import MLPLayout

TARGET = 0.5


def sphere(x):
    """Smooth, maximised at every parameter = TARGET."""
    return -np.square(np.asarray(x, dtype=np.float64) - TARGET).sum(axis=1)


def make(cls, n=6, seed=0, **settings):
    """The algorithm on `n` float32 parameters (what it needs of a representation)."""
    representation = SimpleNamespace(n_params=n, dtype=np.dtype(np.float32))
    return cls(cls.Settings(**settings), representation, np.random.default_rng(seed))


def distance(alg):
    return float(np.linalg.norm(alg.center()[0] - TARGET))


def run(alg, generations, f=sphere):
    for _ in range(generations):
        alg.tell(f(alg.ask()), None)
    return alg


# Small problems each method solves quickly; the defaults are sized for policies.
FAST = {
    OpenAIES: dict(pop_size=20, noise_std=0.1, learning_rate=0.05, l2_coeff=0.0, init="normal"),
    PGPE: dict(pop_size=20, center_learning_rate=0.02, radius_init=0.5),
    ARS: dict(step_size=0.05, noise=0.1, directions=8, top_directions=4),
}
ALGORITHMS = list(FAST)


def fast(cls, **overrides):
    return make(cls, **{**FAST[cls], **overrides})


def pairs(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The + and - ends of mirrored pairs: rows 2i and 2i + 1."""
    return x[0::2], x[1::2]


# ---- OpenAI-ES ----------------------------------------------------------------------------------


def test_search_gradient_is_exact_on_orthogonal_directions():
    # eps_i = sqrt(n) e_i: (1 / n) sum eps_i eps_i^T = I, so g = a exactly for F(x) = a . x.
    a, theta, sigma = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.1, -0.2]), 0.1
    eps = np.sqrt(3) * np.eye(3)
    f_plus, f_minus = (theta + sigma * eps) @ a, (theta - sigma * eps) @ a
    np.testing.assert_allclose(search_gradient(f_plus, f_minus, eps, sigma), a)


def test_search_gradient_is_unbiased_for_a_linear_fitness():
    rng = np.random.default_rng(1)
    a, theta, sigma, k = rng.normal(size=5), rng.normal(size=5), 0.02, 40_000
    eps = rng.standard_normal((k, 5))
    f_plus, f_minus = (theta + sigma * eps) @ a, (theta - sigma * eps) @ a
    g = search_gradient(f_plus, f_minus, eps, sigma)
    # Each component's std is about |a| / sqrt(k), 0.5 % of |a|.
    np.testing.assert_allclose(g, a, atol=0.03 * float(np.linalg.norm(a)))


def test_ranked_gradient_points_along_a_linear_fitness():
    rng = np.random.default_rng(2)
    a, theta, sigma = rng.normal(size=8), np.zeros(8), 0.02
    eps = rng.standard_normal((500, 8))
    fitness = mirrored(theta, sigma * eps).astype(np.float64) @ a  # pair i at rows 2i, 2i + 1
    g = search_gradient(*pairs(centered_ranks(fitness)), eps, sigma)
    assert g @ a / (np.linalg.norm(g) * np.linalg.norm(a)) > 0.9


def test_one_step_is_adam_on_the_ranked_gradient_less_the_weight_decay():
    # Adam's first step is lr * g / (|g| + eps): lr * sign, per parameter. A weight decay much
    # larger than the ranked gradient (|g| <= 0.5 * sqrt(n) / sigma here) pulls every parameter
    # lr towards zero; without it the step follows the gradient's signs.
    for l2, expect in ((0.0, None), (1e6, "decay")):
        alg = make(
            OpenAIES, n=4, pop_size=10, init="normal", init_std=1.0, l2_coeff=l2, learning_rate=0.01
        )
        theta0 = alg.theta.copy()
        x = alg.ask()
        eps = (x[0::2].astype(np.float64) - theta0) / alg.settings.noise_std
        fitness = sphere(x)
        g = search_gradient(*pairs(centered_ranks(fitness)), eps, alg.settings.noise_std)
        alg.tell(fitness, None)
        direction = -np.sign(theta0) if expect else np.sign(g)
        np.testing.assert_allclose(alg.theta - theta0, 0.01 * direction, rtol=1e-4)


def test_weight_decay_shrinks_parameters_the_fitness_ignores():
    def first_two(x):  # only parameters 0 and 1 matter
        return sphere(x[:, :2])

    norms = {}
    for l2 in (0.0, 0.2):
        alg = run(fast(OpenAIES, n=8, init_std=1.0, l2_coeff=l2), 300, first_two)
        norms[l2] = np.linalg.norm(alg.theta[2:])
        assert np.linalg.norm(alg.theta[:2] - TARGET) < 0.05  # the rest is still solved
    # Without decay, Adam random-walks the ignored parameters on the gradient's noise.
    assert norms[0.2] < 0.25 * norms[0.0]


def policy_layout(hidden=(8,), bias=True):
    """A small MLP's layout: 4 observations to 3 discrete actions."""
    head = heads.for_space(gym.spaces.Discrete(3), 0.1, "tanh")
    return MLPLayout((4, *hidden, head.n_outputs), "tanh", head, bias)


@pytest.mark.parametrize("bias", [True, False])
def test_normalised_columns_are_unit_columns_a_small_output_and_zero_biases(bias):
    layout = policy_layout((8, 5), bias)
    theta = normalised_columns(layout, 0.01, np.random.default_rng(0))
    assert theta.shape == (layout.n_params,)
    (w1, b1), (w2, b2), (w3, b3) = layout.unflatten(theta[None].astype(np.float32))
    for w, norm in ((w1, 1.0), (w2, 1.0), (w3, 0.01)):
        assert np.allclose(np.linalg.norm(w[0], axis=0), norm, rtol=1e-6)
    assert not any(b.any() for b in (b1, b2, b3))


def test_openai_es_starts_where_the_reference_code_starts():
    layout = policy_layout()
    representation = SimpleNamespace(n_params=layout.n_params, dtype=layout.dtype, layout=layout)
    alg = OpenAIES(OpenAIES.Settings(), representation, np.random.default_rng(4))
    assert np.array_equal(alg.theta, normalised_columns(layout, 0.01, np.random.default_rng(4)))
    normal = OpenAIES(OpenAIES.Settings(init="normal"), representation, np.random.default_rng(4))
    assert np.array_equal(
        normal.theta, 0.1 * np.random.default_rng(4).standard_normal(len(alg.theta))
    )


def test_a_run_made_before_init_existed_keeps_the_normal_start(tmp_path):
    cfg = evolve.make_config(None, {**TINY, "run.algorithm": "openai-es", "run.generations": 1})
    path = evolve.run(cfg, name="then", directory=tmp_path).path / "config.toml"
    assert load_file(path).algorithm.init == "normc"
    path.write_text(path.read_text().replace('init = "normc"\n', ""))  # as evolve 0.3 wrote it
    assert load_file(path).algorithm.init == "normal"


def test_openai_es_converges_on_a_sphere():
    alg = fast(OpenAIES, n=10, init_std=0.0)
    start = distance(alg)
    run(alg, 300)
    assert distance(alg) < 0.1 * start


# ---- PGPE and ClipUp ----------------------------------------------------------------------------


def test_clipup_normalises_the_gradient_and_clips_the_velocity():
    clipup = ClipUp(2, step_size=0.5, max_speed=1.0, momentum=0.9)
    assert clipup.max_speed == 1.0
    x = np.zeros(2)
    # |g| does not matter, only its direction (0.6, 0.8): v1 = 0.5 (0.6, 0.8).
    x = clipup.step(x, np.array([300.0, 400.0]))
    np.testing.assert_allclose(clipup.velocity, [0.3, 0.4])
    # v2 = 0.9 v1 + 0.5 (0.6, 0.8) = (0.57, 0.76), |v2| = 0.95 < 1: not clipped.
    x = clipup.step(x, np.array([3.0, 4.0]))
    np.testing.assert_allclose(clipup.velocity, [0.57, 0.76])
    # v3 = (0.813, 1.084), |v3| = 1.355 > 1: clipped to length 1.
    x = clipup.step(x, np.array([3.0, 4.0]))
    np.testing.assert_allclose(clipup.velocity, [0.6, 0.8])
    np.testing.assert_allclose(x, [0.3 + 0.57 + 0.6, 0.4 + 0.76 + 0.8])
    # Against the velocity: 0.9 (0.6, 0.8) - 0.5 (0.6, 0.8) = 0.4 (0.6, 0.8).
    clipup.step(x, np.array([-3.0, -4.0]))
    np.testing.assert_allclose(clipup.velocity, [0.24, 0.32])
    # A zero gradient only lets the momentum decay.
    clipup.step(x, np.zeros(2))
    np.testing.assert_allclose(clipup.velocity, [0.216, 0.288])


def test_clipup_max_speed_defaults_to_twice_the_step_size_and_round_trips():
    clipup = ClipUp(3, step_size=0.15)
    assert clipup.max_speed == pytest.approx(0.3)
    clipup.step(np.zeros(3), np.array([1.0, 2.0, 3.0]))
    arrays, meta = clipup.state()
    json.dumps(meta)
    other = ClipUp(3, step_size=1.0, max_speed=9.0, momentum=0.1)
    other.restore(arrays, meta)
    g = np.array([-1.0, 0.5, 2.0])
    np.testing.assert_array_equal(clipup.step(np.ones(3), g), other.step(np.ones(3), g))
    with pytest.raises(ValueError):
        ClipUp(2, 0.1).restore(arrays, meta)


def test_pgpe_gradients_by_hand():
    # One pair, eps = (1, 2), sigma = (0.5, 0.1); w(+) = 0.5, w(-) = -0.5.
    eps, stdev = np.array([[1.0, 2.0]]), np.array([0.5, 0.1])
    grad_mu, grad_sigma = pgpe_gradients(np.array([0.5]), np.array([-0.5]), eps, stdev)
    np.testing.assert_allclose(grad_mu, [0.5 * 1.0 * 0.5, 0.5 * 2.0 * 0.1])
    np.testing.assert_allclose(grad_sigma, [0.0, 0.0])  # (w+ + w-) / 2 = 0
    # Both ends good (average 0.25): sigma (eps^2 - 1) * 0.25 = (0, 0.075).
    _, grad_sigma = pgpe_gradients(np.array([0.5]), np.array([0.0]), eps, stdev)
    np.testing.assert_allclose(grad_sigma, [0.0, 0.25 * 0.1 * 3.0])


def test_stdev_changes_are_clipped_relative_to_each_std():
    stdev = np.array([1.0, 1.0, 1.0, 0.01])
    new = clipped_stdev(stdev, np.array([5.0, -5.0, 0.5, -0.5]), 0.1, 0.2)
    np.testing.assert_allclose(new, [1.2, 0.8, 1.05, 0.008])


def test_pgpe_widens_the_std_where_spread_pays_and_narrows_it_where_it_costs():
    def spread(x):  # wider along parameter 0 is better, along parameter 1 worse
        return np.abs(x[:, 0].astype(np.float64)) - np.abs(x[:, 1].astype(np.float64))

    for rate, bounded in ((0.1, False), (100.0, True)):
        alg = make(PGPE, n=2, pop_size=200, radius_init=np.sqrt(2), stdev_learning_rate=rate)
        run(alg, 1, spread)
        assert alg.stdev[0] > 1.0 > alg.stdev[1]
        assert np.all(np.abs(alg.stdev - 1.0) <= 0.2 + 1e-12)
        if bounded:  # a huge learning rate hits the 20 % limit exactly
            np.testing.assert_allclose(alg.stdev, [1.2, 0.8])


def test_pgpe_stdev_starts_at_radius_over_sqrt_n():
    alg = make(PGPE, n=16, radius_init=2.0)
    np.testing.assert_allclose(alg.stdev, 0.5)
    assert np.linalg.norm(alg.stdev) == pytest.approx(2.0)


def test_pgpe_converges_on_a_sphere():
    alg = fast(PGPE, n=10)
    start = distance(alg)
    run(alg, 200)
    assert distance(alg) < 0.1 * start


# ---- ARS ----------------------------------------------------------------------------------------


def test_ars_step_by_hand():
    # Three directions; b = 2 keeps the best by max(r+, r-): k = 1 (max 4) and k = 0 (max 3),
    # not k = 2 (max 2.5) even though its difference |r+ - r-| = 2.5 is larger than k = 0's 2.
    deltas = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    r_plus, r_minus = np.array([1.0, 4.0, 2.5]), np.array([3.0, 0.0, 0.0])
    # sigma_R is the std of the four rewards used, {1, 3, 4, 0}: mean 2, variance 2.5.
    # theta += 0.1 / (2 sqrt(2.5)) ((1 - 3) (1, 0) + (4 - 0) (0, 1)).
    expected = 0.1 / (2 * np.sqrt(2.5)) * np.array([-2.0, 4.0])
    np.testing.assert_allclose(ars_step(r_plus, r_minus, deltas, 2, 0.1), expected)


def test_ars_step_uses_every_direction_when_b_is_n():
    deltas = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    r_plus, r_minus = np.array([1.0, 4.0, 2.5]), np.array([3.0, 0.0, 0.0])
    sigma_r = np.std([1.0, 4.0, 2.5, 3.0, 0.0, 0.0])
    expected = 0.1 / (3 * sigma_r) * np.array([-2.0 + 2.5, 4.0 + 2.5])
    np.testing.assert_allclose(ars_step(r_plus, r_minus, deltas, 3, 0.1), expected)
    assert ARSSettings(directions=3, top_directions=0).top == 3


def test_ars_step_drops_failed_pairs_and_stands_still_without_information():
    deltas = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    r_plus, r_minus = np.array([np.nan, 4.0, 2.5]), np.array([3.0, 0.0, 0.0])
    # Pair 0 failed: the top 2 valid are pairs 1 and 2; sigma_R over {4, 0, 2.5, 0}.
    sigma_r = np.std([4.0, 0.0, 2.5, 0.0])
    expected = 0.1 / (2 * sigma_r) * (4.0 * deltas[1] + 2.5 * deltas[2])
    np.testing.assert_allclose(ars_step(r_plus, r_minus, deltas, 2, 0.1), expected)
    # Only one valid pair: it alone is used (b shrinks to 1).
    r_minus[2] = np.inf
    np.testing.assert_allclose(ars_step(r_plus, r_minus, deltas, 2, 0.1), 0.1 / 2.0 * 4 * deltas[1])
    # No valid pair, or rewards all equal (sigma_R = 0): no step.
    nan = np.full(3, np.nan)
    np.testing.assert_array_equal(ars_step(nan, nan, deltas, 2, 0.1), np.zeros(2))
    np.testing.assert_array_equal(ars_step(np.ones(3), np.ones(3), deltas, 2, 0.1), np.zeros(2))


def test_ars_tell_steps_from_zero_along_its_own_deltas():
    alg = make(ARS, n=3, seed=7, directions=3, top_directions=2, noise=0.05, step_size=0.1)
    np.testing.assert_array_equal(alg.theta, np.zeros(3))
    # The deltas are the generator's first standard-normal draws, one row per direction.
    deltas = np.random.default_rng(7).standard_normal((3, 3))
    x = alg.ask()
    np.testing.assert_allclose(x[0::2], 0.05 * deltas, rtol=1e-6)
    np.testing.assert_allclose(x[1::2], -0.05 * deltas, rtol=1e-6)
    fitness = np.array([1.0, 3.0, 4.0, 0.0, 2.5, 0.0])
    alg.tell(fitness, None)
    np.testing.assert_allclose(alg.theta, ars_step(*pairs(fitness), deltas, 2, 0.1))


def test_ars_defaults_to_a_linear_policy():
    assert ARS.config_defaults == {"policy": {"hidden": []}}


def test_ars_converges_on_a_sphere():
    alg = fast(ARS, n=10)
    start = distance(alg)
    run(alg, 200)
    assert distance(alg) < 0.1 * start


# ---- settings -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("section", "values", "key", "names"),
    [
        ("openai-es", {"noise_std": -0.02}, "noise_std", None),
        ("openai-es", {"pop_size": 7}, "pop_size", None),
        ("openai-es", {"pop_size": 1}, "pop_size", None),
        ("openai-es", {"learning_rate": 0.0}, "learning_rate", None),
        ("openai-es", {"init": "xavier"}, "init", None),
        ("pgpe", {"radius_init": -1.0}, "radius_init", None),
        ("pgpe", {"pop_size": 9}, "pop_size", None),
        ("pgpe", {"pop_size": 0}, "pop_size", None),
        ("pgpe", {"stdev_max_change": 1.0}, "stdev_max_change", None),
        ("pgpe", {"max_speed": -1.0}, "max_speed", None),
        ("ars", {"noise": -0.1}, "noise", None),
        ("ars", {"directions": 4, "top_directions": 5}, "top_directions", "directions (4)"),
        ("ars", {"directions": 0, "top_directions": 0}, "directions", None),
    ],
)
def test_bad_settings_are_refused_naming_the_key(section, values, key, names):
    with pytest.raises(UsageError) as info:
        Config.defaults().replace(section, **values)
    assert f"{section}.{key} = " in str(info.value)
    if names:
        assert names in str(info.value)


@pytest.mark.parametrize("cls", ALGORITHMS)
def test_default_settings_have_no_problems(cls):
    assert cls.Settings().check() == []


# ---- the contract, for all three ----------------------------------------------------------------


def saved(alg):
    """`alg.state()` through an .npz without pickle and JSON, as a checkpoint stores it."""
    arrays, meta = alg.state()
    assert all(a.dtype != object for a in arrays.values())
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    buffer.seek(0)
    with np.load(buffer, allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files}
    return arrays, json.loads(json.dumps(meta))


def trace(alg, generations, f=sphere):
    """The candidates asked for and the centres, generation by generation."""
    out = []
    for _ in range(generations):
        x = alg.ask()
        out += [x.copy(), alg.center()]
        alg.tell(f(x), None)
    return out + [alg.center()]


@pytest.mark.parametrize("cls", ALGORITHMS)
@pytest.mark.parametrize("pending", [False, True], ids=["between", "after-ask"])
def test_state_round_trip_is_exact(cls, pending):
    alg = run(fast(cls, seed=3), 4)
    if pending:
        alg.ask()
    arrays, meta = saved(alg)
    fresh = fast(cls, seed=99)
    fresh.restore(arrays, meta)
    for a, b in zip(trace(alg, 4), trace(fresh, 4), strict=True):
        assert a.dtype == b.dtype and np.array_equal(a, b)


@pytest.mark.parametrize("cls", ALGORITHMS)
def test_seeded_runs_are_identical_and_seeds_differ(cls):
    first, second, other = (trace(fast(cls, seed=s), 3) for s in (5, 5, 6))
    assert all(np.array_equal(a, b) for a, b in zip(first, second, strict=True))
    assert not np.array_equal(first[0], other[0])


@pytest.mark.parametrize("cls", ALGORITHMS)
def test_ask_is_stable_float32_mirrored_and_never_touches_the_global_rng(cls):
    np.random.seed(0)
    alg = fast(cls, n=5)
    x = alg.ask()
    assert x.dtype == np.float32 and x.shape == (2 * alg.pairs, 5)
    assert alg.ask() is x
    center = alg.center()
    assert center.dtype == np.float32 and center.shape == (1, 5)
    np.testing.assert_allclose((x[0::2] + x[1::2]) / 2, np.repeat(center, alg.pairs, 0), atol=1e-6)
    alg.tell(sphere(x), None)
    assert alg.ask() is not x
    drawn = np.random.random()
    np.random.seed(0)
    assert np.random.random() == drawn  # the global generator was not advanced


@pytest.mark.parametrize("cls", ALGORITHMS)
def test_failed_candidates_do_not_stop_progress(cls):
    def flaky(x):  # every fifth candidate fails, the best of them included
        f = sphere(x)
        f[::5] = np.nan
        return f

    alg = fast(cls, n=10)
    start = distance(alg)
    run(alg, 200, flaky)
    arrays, _ = alg.state()
    assert all(np.isfinite(a).all() for a in arrays.values())
    assert distance(alg) < 0.2 * start


@pytest.mark.parametrize("cls", ALGORITHMS)
def test_an_all_failed_generation_changes_nothing_but_the_noise(cls):
    alg = run(fast(cls), 3)
    before, _ = alg.state()
    x = alg.ask()
    alg.tell(np.full(len(x), np.nan), None)
    after, _ = alg.state()
    assert before.keys() == after.keys()
    assert all(np.array_equal(before[k], after[k]) for k in before)
    assert not np.array_equal(alg.ask(), x)


@pytest.mark.parametrize("cls", ALGORITHMS)
def test_tell_checks_its_input(cls):
    alg = fast(cls)
    with pytest.raises(RuntimeError):
        alg.tell(np.zeros(2 * alg.pairs), None)
    x = alg.ask()
    with pytest.raises(ValueError):
        alg.tell(np.zeros(len(x) + 1), None)
