"""PPO, the gradient baseline evolution is compared against.

The algorithm (`algorithm`), its mathematics (`objective`: GAE, the clipped loss and its gradient,
on the networks' gradients of `evolve.algorithms.gradients`) and its candidate for Box actions
(`representation`: the MLP row with a learned log std).
"""

from evolve.algorithms.ppo.algorithm import PPO

__all__ = ["PPO"]
