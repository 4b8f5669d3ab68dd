import numpy as np
import pytest

from evolve.policies.heads import BinaryHead, BoxHead, CategoricalHead
from evolve.policies.mlp import ACTIVATIONS, MLPActor, MLPLayout


def reference_forward(layout, flat, obs):
    """One individual, one observation, plain Python loops over the flat vector."""
    h = [float(x) for x in obs]
    offset = 0
    sizes = layout.sizes
    for k, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        w = flat[offset : offset + n_in * n_out].reshape(n_in, n_out)
        offset += n_in * n_out
        b = flat[offset : offset + n_out]
        offset += n_out
        h = [sum(h[i] * float(w[i, j]) for i in range(n_in)) + float(b[j]) for j in range(n_out)]
        if k < len(sizes) - 2:
            h = [float(ACTIVATIONS[layout.activation](np.float64(v))) for v in h]
    return np.array(h)


@pytest.mark.parametrize("activation", sorted(ACTIVATIONS))
def test_forward_matches_layer_by_layer_reference(activation):
    layout = MLPLayout((4, 6, 5, 3), activation, CategoricalHead(3))
    rng = np.random.default_rng(0)
    params = rng.normal(size=(3, layout.n_params)).astype(np.float32)
    obs = rng.normal(size=(3, 2, 4)).astype(np.float32)
    out = layout.outputs(layout.unflatten(params), obs)
    assert out.shape == (3, 2, 3) and out.dtype == np.float32
    for p in range(3):
        for e in range(2):
            np.testing.assert_allclose(
                out[p, e], reference_forward(layout, params[p], obs[p, e]), rtol=1e-5, atol=1e-5
            )


def test_a_layout_without_biases_plays_zero_biases():
    with_bias = MLPLayout((4, 6, 3), "tanh", CategoricalHead(3))
    without = MLPLayout((4, 6, 3), "tanh", CategoricalHead(3), bias=False)
    assert without.n_params == 4 * 6 + 6 * 3 and with_bias.n_params == without.n_params + 6 + 3
    rng = np.random.default_rng(0)
    weights = rng.normal(size=(2, without.n_params)).astype(np.float32)
    w1, w2 = weights[:, :24], weights[:, 24:]
    zeros = np.zeros((2, 6), np.float32), np.zeros((2, 3), np.float32)
    padded = np.concatenate([w1, zeros[0], w2, zeros[1]], axis=1)
    obs = rng.normal(size=(2, 5, 4)).astype(np.float32)
    out = without.outputs(without.unflatten(weights), obs)
    assert np.array_equal(out, with_bias.outputs(with_bias.unflatten(padded), obs))
    assert all(not b.any() for _, b in without.unflatten(weights))


def test_a_float64_layout_computes_in_float64():
    layout = MLPLayout((4, 6, 3), "tanh", CategoricalHead(3), precision="float64")
    rng = np.random.default_rng(1)
    params = rng.normal(size=(2, layout.n_params))
    obs = rng.normal(size=(2, 5, 4))
    layers = layout.unflatten(params)
    assert all(w.dtype == b.dtype == np.float64 for w, b in layers)
    out = layout.outputs(layers, obs)
    (w1, b1), (w2, b2) = layers
    expected = np.tanh(obs @ w1 + b1) @ w2 + b2
    assert out.dtype == np.float64 and np.allclose(out, expected, rtol=1e-12, atol=1e-12)


def test_rows_do_not_depend_on_what_else_is_stacked():
    layout = MLPLayout((8, 32, 32, 4), "tanh", CategoricalHead(4))
    rng = np.random.default_rng(1)
    params = rng.normal(size=(50, layout.n_params)).astype(np.float32)
    obs = rng.normal(size=(50, 5, 8)).astype(np.float32)
    full = layout.outputs(layout.unflatten(params), obs)
    for rows in (np.array([3]), np.arange(7, 20), np.array([0, 13, 49])):
        part = layout.outputs(layout.unflatten(params[rows]), obs[rows])
        assert np.array_equal(part, full[rows])


def test_binary_head_is_probability_of_first_action():
    head = BinaryHead()
    z = np.array([[[2.0], [-2.0], [0.0]]], dtype=np.float32)
    assert head.greedy(z).tolist() == [[0, 1, 0]]
    big = np.full((1, 20000, 1), np.log(0.8 / 0.2), dtype=np.float32)  # p(first) = 0.8
    counters = (np.zeros((1, 1)), np.arange(20000)[None, :], np.zeros((1, 1), dtype=np.int64))
    actions = head.sample(big, 123, counters)
    assert abs((actions == 0).mean() - 0.8) < 0.02


def test_categorical_head_greedy_and_sampling_frequencies():
    head = CategoricalHead(3, start=-1)
    z = np.log(np.array([0.2, 0.5, 0.3], dtype=np.float32))
    assert head.greedy(z[None, None]).tolist() == [[0]]  # start + argmax 1
    grid = np.broadcast_to(z, (1, 30000, 3))
    counters = (np.zeros((1, 1)), np.arange(30000)[None, :], np.zeros((1, 1), dtype=np.int64))
    actions = head.sample(grid, 5, counters)
    freq = np.bincount(actions.ravel() + 1, minlength=3) / 30000
    np.testing.assert_allclose(freq, [0.2, 0.5, 0.3], atol=0.02)


def test_box_head_stays_in_bounds():
    head = BoxHead(np.array([-2.0, 0.0]), np.array([2.0, 1.0]), std=0.5)
    z = np.array([[[-50.0, 50.0], [0.0, 0.0]]], dtype=np.float32)
    greedy = head.greedy(z)
    np.testing.assert_allclose(greedy, [[[-2.0, 1.0], [0.0, 0.5]]], atol=1e-6)
    counters = (np.zeros((1, 1)), np.arange(2)[None, :], np.zeros((1, 1), dtype=np.int64))
    sampled = head.sample(z, 9, counters)
    assert sampled.shape == (1, 2, 2) and sampled.dtype == np.float32
    assert (sampled >= head.low).all() and (sampled <= head.high).all()
    assert not np.array_equal(sampled[0, 1], greedy[0, 1])


def test_clipping_box_head_acts_with_the_outputs_themselves():
    low, high = np.array([-2.0, 0.0]), np.array([2.0, 1.0])
    clip, tanh = BoxHead(low, high, std=0.5, actions="clip"), BoxHead(low, high, std=0.5)
    z = np.array([[[-50.0, 50.0], [0.25, 0.5], [1.5, -0.1]]], dtype=np.float32)
    before = z.copy()
    greedy = clip.greedy(z)
    np.testing.assert_array_equal(greedy, [[[-2.0, 1.0], [0.25, 0.5], [1.5, 0.0]]])
    assert greedy.dtype == np.float32 and np.array_equal(z, before)  # z left as it was
    counters = (np.zeros((1, 1)), np.arange(3)[None, :], np.zeros((1, 1), dtype=np.int64))
    sampled = clip.sample(z, 9, counters)
    # the same Gaussian draw as the tanh head's, clipped instead of squashed
    u = np.arctanh((tanh.sample(z, 9, counters) - tanh.low) / tanh._range * 2 - 1)
    np.testing.assert_allclose(sampled, np.clip(u, low, high), atol=1e-4)


def test_raw_box_head_hands_the_outputs_on_unclipped():
    low, high = np.array([-2.0, 0.0]), np.array([2.0, 1.0])
    raw, clip = BoxHead(low, high, std=0.5, actions="raw"), BoxHead(low, high, 0.5, "clip")
    z = np.array([[[-50.0, 50.0], [0.25, 0.5]]], dtype=np.float32)
    assert np.array_equal(raw.greedy(z), z) and raw.greedy(z).dtype == np.float32
    counters = (np.zeros((1, 1)), np.arange(2)[None, :], np.zeros((1, 1), dtype=np.int64))
    sampled = raw.sample(z, 9, counters)
    assert np.array_equal(np.clip(sampled, low, high), clip.sample(z, 9, counters))
    assert raw.describe()[0] == {"kind": "raw_box"}
    with pytest.raises(ValueError, match="one of tanh, clip, raw"):
        BoxHead(low, high, 0.5, "squash")


def test_actor_sampling_depends_on_individual_ids_not_chunk_position():
    layout = MLPLayout((3, 4, 1), "elu", BinaryHead())
    rng = np.random.default_rng(2)
    params = rng.normal(size=(6, layout.n_params)).astype(np.float32) * 0.01
    obs = rng.normal(size=(6, 50, 3)).astype(np.float32)
    whole, _ = MLPActor(layout, params, sample_key=4).act(obs, 7)
    tail, _ = MLPActor(layout, params[3:], ids=np.arange(3, 6), sample_key=4).act(obs[3:], 7)
    assert np.array_equal(whole[3:], tail)
    sub = MLPActor(layout, params, sample_key=4).subset(np.array([1, 4]))
    assert np.array_equal(sub.act(obs[[1, 4]], 7)[0], whole[[1, 4]])


def test_actor_flags_non_finite_outputs():
    layout = MLPLayout((2, 1), "tanh", BinaryHead())
    params = np.array([[1.0, 1.0, 0.0], [np.inf, 0.0, 0.0]], dtype=np.float32)
    obs = np.array([[[1.0, 1.0]], [[-1.0, 0.0]]], dtype=np.float32)
    _, finite = MLPActor(layout, params).act(obs, 0)
    assert finite.tolist() == [[True], [False]]


def test_unflatten_rejects_wrong_sizes():
    layout = MLPLayout((2, 3, 1), "tanh", BinaryHead())
    assert layout.n_params == 2 * 3 + 3 + 3 * 1 + 1
    with pytest.raises(ValueError, match="expected parameters shaped"):
        layout.unflatten(np.zeros((2, 5), dtype=np.float32))
