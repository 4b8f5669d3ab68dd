"""A Gymnasium env of your own, registered by its module and evolved by evolve.

    python examples/custom_env.py

`Corridor-v0` is a point on a line that must reach x = 1 from x = 0 by pushing left or right.
The env id `custom_env:Corridor-v0` makes gymnasium import this module first (in the main
process and in every worker), which registers the env; the CLI takes the same id:

    cd examples && evolve run --env custom_env:Corridor-v0 --target -15
"""

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import evolve


class Corridor(gym.Env):
    """Reach x = 1 from x = 0: each step pushes the velocity left or right, reward -1 a step."""

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Box(-2.0, 2.0, shape=(2,), dtype=np.float32)
        self.action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        """At x = 0, with a small random velocity drawn from the env's seeded generator."""
        super().reset(seed=seed)
        self.x, self.v = 0.0, float(self.np_random.uniform(-0.05, 0.05))
        return self._obs(), {}

    def step(self, action):
        """Push left (0) or right (1); the episode ends at x = 1."""
        self.v = float(np.clip(self.v + (0.02 if action == 1 else -0.02), -0.2, 0.2))
        self.x = float(np.clip(self.x + self.v, -2.0, 2.0))
        return self._obs(), -1.0, self.x >= 1.0, False, {}

    def _obs(self):
        return np.array([self.x, self.v], dtype=np.float32)


if "Corridor-v0" not in gym.registry:
    gym.register("Corridor-v0", entry_point=Corridor, max_episode_steps=200, reward_threshold=-15)


def main(directory: str | Path = "populations", overrides: dict | None = None) -> evolve.Run:
    """Evolve a GA policy on Corridor-v0 (its threshold, -15, is the target)."""
    cfg = evolve.make_config(
        None, {"env.id": "custom_env:Corridor-v0", "ga.pop_size": 50, **(overrides or {})}
    )
    run = evolve.run(cfg, directory=directory)
    best = run.history["best"][-1]
    print(f"{run.path}: {run.outcome.reason}, best training return {best:.0f}")
    return run


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))  # where gymnasium finds `custom_env`
    main(*sys.argv[1:2])
