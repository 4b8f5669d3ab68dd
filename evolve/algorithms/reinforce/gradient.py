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

The network is our own `MLPLayout` (the one the GA evolves), differentiated by hand in
`evolve.algorithms.gradients`, which PPO shares: `forward`, `log_prob` and `log_prob_gradient`
are that module's (what an action is, per head, is said there). For `BinaryHead`, Géron's target
y = 1 - action is our 1 - i, and his cross-entropy's gradient p - y is minus our score.
"""

import numpy as np

from evolve.algorithms.gradients import forward, log_prob, log_prob_gradient

__all__ = [
    "discounted_returns",
    "forward",
    "log_prob",
    "log_prob_gradient",
    "normalized_advantages",
]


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
