"""The mathematics of the REINFORCE baseline, in plain numpy: returns, advantages, gradient, Adam.

This follows the policy-gradient section of Géron's "Hands-On Machine Learning" (the CartPole
example, itself Williams' 1992 REINFORCE) line by line:

1. play `episodes` episodes with the stochastic policy, recording each step's observation, action
   and reward;
2. `discounted_returns`: each action's return G_t = r_t + discount * G_{t+1} (Géron's
   `discount_rewards`);
3. `normalized_advantages`: the returns of all the iteration's episodes, concatenated, minus their
   mean, divided by their (population, ddof=0) std (Géron's `discount_and_normalize_rewards`);
4. `log_prob_gradient`: the gradient of J = mean_t A_t * log pi(a_t | s_t), the mean taken over
   every step of every episode of the iteration. Géron minimises the binary cross-entropy
   -log pi(a_t | s_t) weighted by A_t, which is the same thing with the opposite sign;
5. `Adam.step` moves the parameters *up* that gradient (gradient ascent on J).

The network is our own `MLPLayout` (the one the GA evolves), differentiated by hand: `forward`
keeps every layer's input and pre-activation, `log_prob_gradient` runs the chain rule back through
them. Everything here runs in float64, on one parameter vector `(D,)` in `MLPLayout.unflatten`'s
order: for each layer, the weights row-major `(inputs, outputs)`, then the biases.

What an action is, per head (the score d log pi / dz is with respect to the network outputs z):

- `BinaryHead`: env action values `(N,)` integers, index i = action - start in {0, 1}. The single
  output's p = sigmoid(z) is the probability of the *first* action, so log pi = log sigmoid(z) for
  i = 0 and log(1 - sigmoid(z)) for i = 1; the score is (1 - i) - p. Géron's target y = 1 - action
  is our 1 - i, and his cross-entropy's gradient p - y is minus our score.
- `CategoricalHead`: env action values `(N,)` integers, index i = action - start; log pi is the log
  softmax of z at i; the score is onehot(i) - softmax(z).
- `BoxHead`: the pre-squash Gaussian samples u `(N, k)`, *not* the env actions: u = z + std * eps,
  and the env got low + (tanh(u) + 1) / 2 * (high - low). log pi is the log density of u under
  N(z, std^2 I); the score is (u - z) / std^2. The density of the squashed action adds the log of
  the squashing's Jacobian, a function of u alone, not of the parameters, so it would add nothing
  to the gradient and is left out.
"""

from dataclasses import dataclass

import numpy as np

from evolve.policies.heads import BinaryHead, BoxHead, CategoricalHead
from evolve.policies.mlp import ACTIVATIONS, MLPLayout


def discounted_returns(rewards: np.ndarray, discount: float) -> np.ndarray:
    """Each step's discounted return in one episode: G_t = r_t + discount * G_{t+1}.

    Args:
        rewards: `(T,)` the episode's rewards, in order.
        discount: the discount factor gamma (0.95 in the classic CartPole example).

    Returns:
        `(T,)` float64 returns; the last step's return is its own reward.

    >>> discounted_returns(np.array([10.0, 0.0, -50.0]), discount=0.8).tolist()
    [-22.0, -40.0, -50.0]

    """
    rewards = np.asarray(rewards, dtype=np.float64)
    if rewards.ndim != 1:
        raise ValueError(f"expected one episode's rewards shaped (T,), got {rewards.shape}")
    returns = np.empty_like(rewards)
    following = 0.0
    for t in reversed(range(len(rewards))):
        following = rewards[t] + discount * following
        returns[t] = following
    return returns


def normalized_advantages(returns: list[np.ndarray]) -> list[np.ndarray]:
    """Normalise all the episodes' returns together: subtract their mean, divide by their std.

    The mean and the population std (ddof=0, numpy's default) are over every step of every episode,
    concatenated. When every return is the same the std is 0, and so is every return minus the mean:
    the advantages are then all zeros (nothing to prefer), not 0 / 0.

    Args:
        returns: one `(T_e,)` array of discounted returns per episode.

    Returns:
        One `(T_e,)` float64 array of advantages per episode, in the same order.

    """
    flat = np.concatenate([np.asarray(r, dtype=np.float64).ravel() for r in returns])
    if flat.size == 0:
        raise ValueError("no returns to normalise")
    if np.all(flat == flat[0]):  # std == 0: return the exact zeros, not 0 / 0 or rounding noise
        return [np.zeros(np.shape(r)) for r in returns]
    mean = flat.mean()
    std = flat.std()
    return [(np.asarray(r, dtype=np.float64) - mean) / std for r in returns]


Layer64 = tuple[np.ndarray, np.ndarray]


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


def _box_samples(head: BoxHead, actions: np.ndarray, z: np.ndarray) -> np.ndarray:
    u = np.asarray(actions, dtype=np.float64)
    if u.shape != z.shape:
        raise ValueError(f"expected pre-squash samples u shaped {z.shape}, got {u.shape}")
    if not head.std > 0:
        raise ValueError(f"BoxHead std must be positive, got {head.std}")
    return u


def log_prob(
    layout: MLPLayout, params: np.ndarray, obs: np.ndarray, actions: np.ndarray
) -> np.ndarray:
    """The log-probabilities log pi(a_t | s_t) per step, `(N,)` (module docstring: `actions`)."""
    z = forward(layout, params, obs).z
    head = layout.head
    if isinstance(head, BinaryHead):
        i = _action_index(head, actions, 2)
        return np.where(i == 0, _log_sigmoid(z[:, 0]), _log_sigmoid(-z[:, 0]))
    if isinstance(head, CategoricalHead):
        i = _action_index(head, actions, head.n_outputs)
        return _log_softmax(z)[np.arange(len(i)), i]
    if isinstance(head, BoxHead):
        u = _box_samples(head, actions, z)
        std = head.std
        return (-0.5 * ((u - z) / std) ** 2 - np.log(std) - 0.5 * np.log(2 * np.pi)).sum(axis=1)
    raise TypeError(f"unsupported action head {type(head).__name__}")


def _score(layout: MLPLayout, z: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The score d log pi(a_t | s_t) / dz_t per step, `(N, n_outputs)`."""
    head = layout.head
    if isinstance(head, BinaryHead):
        i = _action_index(head, actions, 2)
        p_first = np.exp(_log_sigmoid(z[:, 0]))
        return ((1 - i) - p_first)[:, None]
    if isinstance(head, CategoricalHead):
        i = _action_index(head, actions, head.n_outputs)
        return np.eye(head.n_outputs)[i] - np.exp(_log_softmax(z))
    if isinstance(head, BoxHead):
        u = _box_samples(head, actions, z)
        return (u - z) / head.std**2
    raise TypeError(f"unsupported action head {type(head).__name__}")


def log_prob_gradient(
    layout: MLPLayout,
    params: np.ndarray,
    obs: np.ndarray,
    actions: np.ndarray,
    advantages: np.ndarray,
) -> np.ndarray:
    """The gradient of J = mean_t advantages[t] * log pi(actions[t] | obs[t]) w.r.t. the parameters.

    Backpropagation by hand: dJ/dz_t = A_t * score_t / N at the outputs, then for each layer k from
    the last, with input h and pre-activation a = h @ w + b:
    dJ/dw = h^T @ dJ/da, dJ/db = sum_t dJ/da, and dJ/da_{k-1} = (dJ/da @ w^T) * activation'(a_{k-1}).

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
    net = layers(layout, params)
    delta = advantages[:, None] * _score(layout, run.z, actions) / len(run.z)  # dJ/dz
    grads: list[np.ndarray] = []
    for k in reversed(range(len(net))):
        w, _ = net[k]
        bias = [delta.sum(axis=0)] if layout.bias else []
        grads[:0] = [(run.inputs[k].T @ delta).ravel(), *bias]
        if k > 0:
            delta = (delta @ w.T) * _activation_derivative(layout.activation, run.pre[k - 1])
    return np.concatenate(grads)
