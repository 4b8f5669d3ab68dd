"""The mathematics of PPO (Schulman et al. 2017), in plain numpy: GAE, the loss and its gradient.

- `gae`: generalised advantage estimation (Schulman et al. 2016) on one episode, bootstrapped
  from the value of the final observation when the time limit truncated it, from 0 when it
  terminated: delta_t = r_t + gamma V(s_{t+1}) - V(s_t), A_t = delta_t + gamma lambda A_{t+1},
  and the value targets R_t = A_t + V(s_t).
- `loss`: on a minibatch of B steps, with r_t = exp(log pi(a_t|s_t) - log pi_old(a_t|s_t)),
  L = -mean_t min(r_t A_t, clip(r_t, 1 - eps, 1 + eps) A_t)     (the clipped surrogate)
      + vf_coef * mean_t (R_t - V'_t)^2                         (the value loss)
      - ent_coef * mean_t H(pi(.|s_t))                          (the entropy bonus),
  where V'_t = V(s_t), or with `clip_range_vf` > 0 V_old + clip(V(s_t) - V_old, -c, c)
  (Stable-Baselines3's value clipping). The advantages are normalised within the minibatch when
  asked (SB3 does), before the surrogate.
- `loss_gradient`: dL with respect to every parameter, by hand: dL/d log pi_t is -r_t A_t / B
  where the unclipped term is the minimum, 0 where the clipped one is (clip's derivative is 0
  outside [1 - eps, 1 + eps]); dL/dV_t = 2 vf_coef (V'_t - R_t) / B where V' follows V, else 0;
  both run back through the networks with `evolve.algorithms.gradients`.

The parameters are one flat vector: the actor's MLP `(D_a,)`, its log std `(k,)` for a Box head
(none for a discrete one), then the value network `(D_v,)` (`Parameters`).
"""

from dataclasses import dataclass

import numpy as np

from evolve.algorithms import gradients
from evolve.policies.mlp import MLPLayout


def gae(
    rewards: np.ndarray,
    values: np.ndarray,
    final_value: float,
    discount: float,
    lam: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Advantages and value targets of one episode, `(T,)` each.

    Args:
        rewards: `(T,)` the rewards (already scaled, if they are).
        values: `(T,)` V(s_t) of the observations before each action.
        final_value: V of the observation after the last step if the episode was truncated, 0
            if it terminated (nothing follows a terminal state).
        discount: gamma.
        lam: lambda; 1 gives the discounted return minus V, 0 the one-step TD error.

    >>> a, r = gae(np.array([1.0, 1.0]), np.array([0.5, 0.5]), 0.0, discount=0.5, lam=1.0)
    >>> a.tolist(), r.tolist()
    ([1.0, 0.5], [1.5, 1.0])

    """
    rewards = np.asarray(rewards, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    if rewards.ndim != 1 or values.shape != rewards.shape:
        raise ValueError(
            f"expected rewards and values shaped (T,), got {rewards.shape}, {values.shape}"
        )
    following = np.append(values[1:], final_value)
    deltas = rewards + discount * following - values
    advantages = np.empty_like(deltas)
    running = 0.0
    for t in reversed(range(len(deltas))):
        running = deltas[t] + discount * lam * running
        advantages[t] = running
    return advantages, advantages + values


@dataclass(frozen=True)
class Parameters:
    """Where the actor, its log std and the value network sit in PPO's one parameter vector."""

    actor: MLPLayout
    critic: MLPLayout
    n_log_std: int  # k for a Box head, 0 for a discrete one

    @property
    def size(self) -> int:
        """Length of the whole vector."""
        return self.actor.n_params + self.n_log_std + self.critic.n_params

    def split(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """The actor's parameters, the log std (None without one) and the critic's."""
        a, k = self.actor.n_params, self.n_log_std
        log_std = theta[a : a + k] if k else None
        return theta[:a], log_std, theta[a + k :]


@dataclass(frozen=True)
class Batch:
    """The steps a minibatch learns from (`N` of them), as the rollout recorded them.

    Attributes:
        obs: `(N, obs_dim)` what the policy saw.
        actions: `(N,)` discrete actions, or `(N, k)` pre-squash samples u.
        old_log_prob: `(N,)` log pi_old(a_t | s_t) of the policy that played.
        old_values: `(N,)` V_old(s_t).
        advantages: `(N,)` GAE advantages (not normalised).
        returns: `(N,)` value targets.
    """

    obs: np.ndarray
    actions: np.ndarray
    old_log_prob: np.ndarray
    old_values: np.ndarray
    advantages: np.ndarray
    returns: np.ndarray

    def __getitem__(self, rows: np.ndarray) -> "Batch":
        """The steps `rows`."""
        return Batch(
            self.obs[rows],
            self.actions[rows],
            self.old_log_prob[rows],
            self.old_values[rows],
            self.advantages[rows],
            self.returns[rows],
        )


@dataclass(frozen=True)
class Coefficients:
    """The loss's hyperparameters: clip ranges, value and entropy weights, normalisation."""

    clip_range: float
    clip_range_vf: float  # 0: the value loss is not clipped
    vf_coef: float
    ent_coef: float
    normalize_advantage: bool


@dataclass(frozen=True)
class Terms:
    """A minibatch's loss and its pieces, with the fraction of ratios beyond the clip."""

    loss: float
    policy_loss: float
    value_loss: float
    entropy: float
    clip_fraction: float


def _advantages(batch: Batch, normalize: bool) -> np.ndarray:
    a = batch.advantages
    if normalize and len(a) > 1:
        return (a - a.mean()) / (a.std() + 1e-8)
    return a


def _value_prediction(values: np.ndarray, batch: Batch, c: Coefficients) -> np.ndarray:
    if c.clip_range_vf > 0:
        return batch.old_values + np.clip(
            values - batch.old_values, -c.clip_range_vf, c.clip_range_vf
        )
    return values


def loss(params: Parameters, theta: np.ndarray, batch: Batch, c: Coefficients) -> Terms:
    """PPO's loss on a minibatch (module docstring), and its pieces."""
    actor, log_std, critic = params.split(np.asarray(theta, dtype=np.float64))
    z = gradients.forward(params.actor, actor, batch.obs).z
    log_prob = gradients.head_log_prob(params.actor.head, z, batch.actions, log_std)
    ratio = np.exp(log_prob - batch.old_log_prob)
    a = _advantages(batch, c.normalize_advantage)
    clipped = np.clip(ratio, 1 - c.clip_range, 1 + c.clip_range)
    policy = -float(np.mean(np.minimum(ratio * a, clipped * a)))
    values = gradients.forward(params.critic, critic, batch.obs).z[:, 0]
    value = float(np.mean((batch.returns - _value_prediction(values, batch, c)) ** 2))
    entropy = float(np.mean(gradients.entropy(params.actor.head, z, log_std)))
    total = policy + c.vf_coef * value - c.ent_coef * entropy
    fraction = float(np.mean(np.abs(ratio - 1) > c.clip_range))
    return Terms(total, policy, value, entropy, fraction)


def loss_gradient(
    params: Parameters, theta: np.ndarray, batch: Batch, c: Coefficients
) -> tuple[np.ndarray, Terms]:
    """dL/dtheta `(size,)` of `loss` on a minibatch, and the loss's pieces."""
    theta = np.asarray(theta, dtype=np.float64)
    actor, log_std, critic = params.split(theta)
    n = len(batch.obs)
    run = gradients.forward(params.actor, actor, batch.obs)
    head = params.actor.head
    log_prob = gradients.head_log_prob(head, run.z, batch.actions, log_std)
    ratio = np.exp(log_prob - batch.old_log_prob)
    a = _advantages(batch, c.normalize_advantage)
    unclipped, clipped = ratio * a, np.clip(ratio, 1 - c.clip_range, 1 + c.clip_range) * a
    # d min(r A, clip(r) A) / d log pi: r A where the unclipped term is the minimum, else 0
    by_log_prob = -np.where(unclipped <= clipped, unclipped, 0.0) / n
    by_actor, by_log_std = gradients.policy_gradient(
        params.actor, actor, run, batch.actions, by_log_prob, -c.ent_coef, log_std
    )
    value_run = gradients.forward(params.critic, critic, batch.obs)
    values = value_run.z[:, 0]
    predicted = _value_prediction(values, batch, c)
    follows = np.ones(n)
    if c.clip_range_vf > 0:
        follows = (np.abs(values - batch.old_values) <= c.clip_range_vf).astype(np.float64)
    by_value = (2.0 * c.vf_coef / n) * (predicted - batch.returns) * follows
    by_critic = gradients.backward(params.critic, critic, value_run, by_value[:, None])
    policy = -float(np.mean(np.minimum(unclipped, clipped)))
    value = float(np.mean((batch.returns - predicted) ** 2))
    entropy = float(np.mean(gradients.entropy(head, run.z, log_std)))
    terms = Terms(
        policy + c.vf_coef * value - c.ent_coef * entropy,
        policy,
        value,
        entropy,
        float(np.mean(np.abs(ratio - 1) > c.clip_range)),
    )
    return np.concatenate([by_actor, by_log_std, by_critic]), terms


def clipped_by_norm(gradient: np.ndarray, max_norm: float) -> np.ndarray:
    """The gradient scaled down to a global L2 norm of at most `max_norm` (as torch's clip)."""
    norm = float(np.linalg.norm(gradient))
    if norm > max_norm:
        return gradient * (max_norm / (norm + 1e-6))
    return gradient
