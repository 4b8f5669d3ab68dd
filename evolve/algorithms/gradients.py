"""The gradients of evolve's MLP policies and value networks, by hand, in float64.

Shared by the policy-gradient methods (REINFORCE, PPO). The network is our own `MLPLayout` (the
one the GA evolves): `forward` keeps every layer's input and pre-activation, `backward` runs the
chain rule back through them from a gradient at the outputs z. Everything here runs in float64, on
one parameter vector `(D,)` in `MLPLayout.unflatten`'s order: for each layer, the weights
row-major `(inputs, outputs)`, then the biases.

What an action is, per head (the score d log pi / dz is with respect to the network outputs z):

- `BinaryHead`: env action values `(N,)` integers, index i = action - start in {0, 1}. The single
  output's p = sigmoid(z) is the probability of the *first* action, so log pi = log sigmoid(z) for
  i = 0 and log(1 - sigmoid(z)) for i = 1; the score is (1 - i) - p.
- `CategoricalHead`: env action values `(N,)` integers, index i = action - start; log pi is the log
  softmax of z at i; the score is onehot(i) - softmax(z).
- `BoxHead`: the pre-squash Gaussian samples u `(N, k)`, *not* the env actions: u = z + std * eps,
  and the env got the tanh of u scaled to the bounds, or u clipped to them. log pi is the log
  density of u under N(z, diag(std^2)); the score is (u - z) / std^2. The density of the squashed
  action adds the log of the squashing's Jacobian, a function of u alone, not of the parameters,
  so it would add nothing to the gradient and is left out. The std is the head's own (a fixed
  scalar, REINFORCE), or `exp(log_std)` of a learned state-independent `(k,)` log std (PPO),
  whose score is ((u - z) / std)^2 - 1.

The entropy H of each step's action distribution, and dH/dz: for `BinaryHead` with p = sigmoid(z),
H = -p log p - (1 - p) log(1 - p) and dH/dz = -z p (1 - p); for `CategoricalHead`,
H = -sum_j p_j log p_j and dH/dz_j = -p_j (log p_j + H); for the Gaussian, H = sum_j log std_j +
k (1 + log 2 pi) / 2, independent of z, with dH/d log std_j = 1.

A value network is an MLP whose head is one linear output (`value_layout`).
"""

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from evolve.policies import noise
from evolve.policies.heads import ActionHead, BinaryHead, BoxHead, CategoricalHead
from evolve.policies.mlp import ACTIVATIONS, MLPLayout

if TYPE_CHECKING:
    from evolve.evaluation import Evaluation

Layer64 = tuple[np.ndarray, np.ndarray]
GAUSSIAN_ENTROPY = 0.5 * (1.0 + np.log(2 * np.pi))
"""The entropy of N(0, 1), per dimension; a Gaussian's is this plus log std."""


class LinearOutput(ActionHead):
    """A value network's head: its one output is the value, no action."""

    n_outputs = 1


def value_layout(obs_dim: int, hidden: tuple[int, ...], activation: str) -> MLPLayout:
    """The layout of a value network: the MLP with one linear output V(s)."""
    return MLPLayout((obs_dim, *hidden, 1), activation, LinearOutput())


def layers(layout: MLPLayout, params: np.ndarray) -> list[Layer64]:
    """Split one flat vector `(D,)` into float64 `(in, out)` weights and `(out,)` biases per layer.

    The same order as `MLPLayout.unflatten`, which works in float32 on `(P, D)` populations.
    """
    params = np.asarray(params, dtype=np.float64)
    if params.shape != (layout.n_params,):
        raise ValueError(f"expected parameters shaped ({layout.n_params},), got {params.shape}")
    result = []
    for p in layout.pieces():
        w = params[p.weights : p.weights + p.inputs * p.outputs].reshape(p.inputs, p.outputs)
        b = np.zeros(p.outputs) if p.biases is None else params[p.biases : p.biases + p.outputs]
        result.append((w, b))
    return result


def _activation_derivative(name: str, x: np.ndarray) -> np.ndarray:
    """The derivative d activation(x) / dx at the pre-activations x (elu with alpha = 1)."""
    if name == "tanh":
        return 1.0 - np.tanh(x) ** 2
    if name == "elu":
        return np.where(x > 0, 1.0, np.exp(np.minimum(x, 0)))
    if name == "relu":
        return (x > 0).astype(np.float64)
    raise ValueError(f"unknown activation {name!r}")


@dataclass(frozen=True)
class Forward:
    """A forward pass with what backpropagation needs.

    Attributes:
        inputs: each layer's input, `(N, in)`; `inputs[0]` is the observations.
        pre: each layer's pre-activation `inputs[k] @ w + b`, `(N, out)`; the last is the output z.

    """

    inputs: list[np.ndarray]
    pre: list[np.ndarray]

    @property
    def z(self) -> np.ndarray:
        """The network outputs `(N, n_outputs)` (the last layer has no activation)."""
        return self.pre[-1]


def forward(layout: MLPLayout, params: np.ndarray, obs: np.ndarray) -> Forward:
    """The float64 forward pass of one MLP `(D,)` on observations `(N, obs_dim)`.

    Computes the same outputs as `MLPLayout.outputs` (which works in float32).
    """
    obs = np.asarray(obs, dtype=np.float64)
    if obs.ndim != 2 or obs.shape[1] != layout.sizes[0]:
        raise ValueError(f"expected observations shaped (N, {layout.sizes[0]}), got {obs.shape}")
    net = layers(layout, params)
    activation = ACTIVATIONS[layout.activation]  # the very functions `MLPLayout.outputs` uses
    inputs, pre = [], []
    h = obs
    for k, (w, b) in enumerate(net):
        inputs.append(h)
        a = h @ w + b
        pre.append(a)
        if k < len(net) - 1:
            h = activation(a)
    return Forward(inputs, pre)


def backward(layout: MLPLayout, params: np.ndarray, run: Forward, delta: np.ndarray) -> np.ndarray:
    """dJ/dparams `(D,)` from dJ/dz `(N, n_outputs)` at the outputs of the forward pass `run`.

    For each layer k from the last, with input h and pre-activation a = h @ w + b:
    dJ/dw = h^T @ dJ/da, dJ/db = sum_t dJ/da (for a layout with biases), and
    dJ/da_{k-1} = (dJ/da @ w^T) * activation'(a_{k-1}).
    """
    net = layers(layout, params)
    grads: list[np.ndarray] = []
    for k in reversed(range(len(net))):
        w, _ = net[k]
        bias = [delta.sum(axis=0)] if layout.bias else []
        grads[:0] = [(run.inputs[k].T @ delta).ravel(), *bias]
        if k > 0:
            delta = (delta @ w.T) * _activation_derivative(layout.activation, run.pre[k - 1])
    return np.concatenate(grads)


def _log_sigmoid(x: np.ndarray) -> np.ndarray:
    return -np.logaddexp(0.0, -x)


def _log_softmax(z: np.ndarray) -> np.ndarray:
    shifted = z - z.max(axis=-1, keepdims=True)
    return shifted - np.log(np.exp(shifted).sum(axis=-1, keepdims=True))


def _action_index(head: BinaryHead | CategoricalHead, actions: np.ndarray, n: int) -> np.ndarray:
    actions = np.asarray(actions)
    if actions.ndim != 1 or not np.issubdtype(actions.dtype, np.integer):
        raise ValueError(
            f"expected integer env actions shaped (N,), got {actions.dtype} {actions.shape}"
        )
    index = actions.astype(np.int64) - head.start
    if np.any((index < 0) | (index >= n)):
        raise ValueError(f"actions outside [{head.start}, {head.start + n - 1}]")
    return index


def _box_samples(actions: np.ndarray, z: np.ndarray) -> np.ndarray:
    u = np.asarray(actions, dtype=np.float64)
    if u.shape != z.shape:
        raise ValueError(f"expected pre-squash samples u shaped {z.shape}, got {u.shape}")
    return u


def _std(head: BoxHead, log_std: np.ndarray | None) -> np.ndarray | float:
    """The Gaussian's std: the head's own, or exp of a learned `(k,)` log std."""
    if log_std is None:
        if not head.std > 0:
            raise ValueError(f"BoxHead std must be positive, got {head.std}")
        return head.std
    log_std = np.asarray(log_std, dtype=np.float64)
    if log_std.shape != (head.n_outputs,):
        raise ValueError(f"expected a log std shaped ({head.n_outputs},), got {log_std.shape}")
    return np.exp(log_std)


def head_log_prob(
    head: ActionHead, z: np.ndarray, actions: np.ndarray, log_std: np.ndarray | None = None
) -> np.ndarray:
    """Log pi(a_t | z_t) per step, `(N,)`, from the network outputs z (module docstring)."""
    if isinstance(head, BinaryHead):
        i = _action_index(head, actions, 2)
        return np.where(i == 0, _log_sigmoid(z[:, 0]), _log_sigmoid(-z[:, 0]))
    if isinstance(head, CategoricalHead):
        i = _action_index(head, actions, head.n_outputs)
        return _log_softmax(z)[np.arange(len(i)), i]
    if isinstance(head, BoxHead):
        u = _box_samples(actions, z)
        std = _std(head, log_std)
        return (-0.5 * ((u - z) / std) ** 2 - np.log(std) - 0.5 * np.log(2 * np.pi)).sum(axis=1)
    raise TypeError(f"unsupported action head {type(head).__name__}")


def log_prob(
    layout: MLPLayout,
    params: np.ndarray,
    obs: np.ndarray,
    actions: np.ndarray,
    log_std: np.ndarray | None = None,
) -> np.ndarray:
    """The log-probabilities log pi(a_t | s_t) per step, `(N,)` (module docstring: `actions`)."""
    return head_log_prob(layout.head, forward(layout, params, obs).z, actions, log_std)


def _score(
    head: ActionHead, z: np.ndarray, actions: np.ndarray, log_std: np.ndarray | None = None
) -> np.ndarray:
    """The score d log pi(a_t | s_t) / dz_t per step, `(N, n_outputs)`."""
    if isinstance(head, BinaryHead):
        i = _action_index(head, actions, 2)
        p_first = np.exp(_log_sigmoid(z[:, 0]))
        return ((1 - i) - p_first)[:, None]
    if isinstance(head, CategoricalHead):
        i = _action_index(head, actions, head.n_outputs)
        return np.eye(head.n_outputs)[i] - np.exp(_log_softmax(z))
    if isinstance(head, BoxHead):
        u = _box_samples(actions, z)
        return (u - z) / _std(head, log_std) ** 2
    raise TypeError(f"unsupported action head {type(head).__name__}")


def entropy(head: ActionHead, z: np.ndarray, log_std: np.ndarray | None = None) -> np.ndarray:
    """The entropy of each step's action distribution, `(N,)` (module docstring)."""
    if isinstance(head, BinaryHead):
        x = z[:, 0]
        p = np.exp(_log_sigmoid(x))
        return -(p * _log_sigmoid(x) + (1 - p) * _log_sigmoid(-x))
    if isinstance(head, CategoricalHead):
        logp = _log_softmax(z)
        return -(np.exp(logp) * logp).sum(axis=1)
    if isinstance(head, BoxHead):
        per_dim = np.broadcast_to(np.log(_std(head, log_std)) + GAUSSIAN_ENTROPY, head.n_outputs)
        return np.full(len(z), per_dim.sum())
    raise TypeError(f"unsupported action head {type(head).__name__}")


def _entropy_score(head: ActionHead, z: np.ndarray) -> np.ndarray:
    """dH/dz per step, `(N, n_outputs)` (zero for the Gaussian, whose entropy is its std's)."""
    if isinstance(head, BinaryHead):
        x = z[:, 0]
        p = np.exp(_log_sigmoid(x))
        return (-x * p * (1 - p))[:, None]
    if isinstance(head, CategoricalHead):
        logp = _log_softmax(z)
        p = np.exp(logp)
        h = -(p * logp).sum(axis=1, keepdims=True)
        return -p * (logp + h)
    if isinstance(head, BoxHead):
        return np.zeros_like(z)
    raise TypeError(f"unsupported action head {type(head).__name__}")


def log_prob_gradient(
    layout: MLPLayout,
    params: np.ndarray,
    obs: np.ndarray,
    actions: np.ndarray,
    advantages: np.ndarray,
) -> np.ndarray:
    """The gradient of J = mean_t advantages[t] * log pi(actions[t] | obs[t]) w.r.t. the parameters.

    dJ/dz_t = A_t * score_t / N at the outputs, then `backward`.

    Args:
        layout: the MLP's sizes, activation and action head.
        params: `(D,)` one flat parameter vector.
        obs: `(N, obs_dim)` the observations of every step of every episode, concatenated.
        actions: the actions taken, `(N,)` env action values for `BinaryHead` and
            `CategoricalHead`, `(N, k)` pre-squash samples u for `BoxHead` (module docstring).
        advantages: `(N,)` the normalised returns, in the same order.

    Returns:
        `(D,)` float64 dJ/dparams, in `MLPLayout.unflatten`'s order. Ascend it to improve the policy
        (`Adam.step` does).

    """
    advantages = np.asarray(advantages, dtype=np.float64)
    run = forward(layout, params, obs)
    if advantages.shape != (len(run.z),):
        raise ValueError(f"expected advantages shaped ({len(run.z)},), got {advantages.shape}")
    delta = advantages[:, None] * _score(layout.head, run.z, actions) / len(run.z)  # dJ/dz
    return backward(layout, params, run, delta)


def policy_gradient(
    layout: MLPLayout,
    params: np.ndarray,
    run: Forward,
    actions: np.ndarray,
    weights: np.ndarray,
    entropy_weight: float,
    log_std: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The gradient of J = sum_t weights[t] log pi(a_t | s_t) + entropy_weight * mean_t H_t.

    `run` is the forward pass of `params` on the steps' observations. With a learned `log_std`
    (a `BoxHead`), J depends on it too: the second array is dJ/d log_std `(k,)`, else empty.
    """
    weights = np.asarray(weights, dtype=np.float64)
    z, head = run.z, layout.head
    if weights.shape != (len(z),):
        raise ValueError(f"expected weights shaped ({len(z)},), got {weights.shape}")
    delta = weights[:, None] * _score(head, z, actions, log_std)
    if entropy_weight:
        delta = delta + (entropy_weight / len(z)) * _entropy_score(head, z)
    by_log_std = np.zeros(0)
    if log_std is not None and isinstance(head, BoxHead):
        standard = (_box_samples(actions, z) - z) / _std(head, log_std)
        by_log_std = weights @ (standard**2 - 1.0) + entropy_weight * np.ones(head.n_outputs)
    return backward(layout, params, run, delta), by_log_std


def box_noise(head: BoxHead, evaluation: "Evaluation") -> np.ndarray:
    """The N(0, 1) noise eps `(N, k)` each recorded step's Box action was sampled with.

    Regenerated from the counter-based noise (`evolve.policies.noise`) of the evaluation's one
    candidate, episode and step, so the pre-squash samples are u = z + std * eps.
    """
    if evaluation.sample_key is None:
        raise ValueError("Box samples are regenerated from a sampled Box evaluation")
    episodes = evaluation.trajectories
    episode = np.concatenate([np.full(len(e.obs), e.episode) for e in episodes])
    step = np.concatenate([np.arange(len(e.obs)) for e in episodes])
    dims = np.arange(head.n_outputs)[None, :]
    ids = np.zeros((len(step), 1), dtype=np.int64)
    return noise.normal(evaluation.sample_key, ids, episode[:, None], step[:, None], dims)
