"""Pendulum-v1: the torque-driven pendulum's Euler step.

Gymnasium's `PendulumEnv.step` on `(n,)` rows. The state is float64 and the action float32 (as
evolve's policies give it), so the torque terms stay float32 where the env's do: `u` is the
clipped float32 action, `0.001 * u**2` and `3 / (m l^2) * u` are float32 (a Python float times a
float32 scalar), and join the float64 terms by promotion.
"""

from typing import Any

import numpy as np

from evolve.envs.dynamics.base import Dynamics, Step
from evolve.envs.dynamics.powers import pow2


class PendulumDynamics(Dynamics):
    """`gymnasium.envs.classic_control.pendulum:PendulumEnv`, all slots in lockstep."""

    ENTRY_POINT = "gymnasium.envs.classic_control.pendulum:PendulumEnv"
    PARAMETERS = frozenset({"g"})

    def configure(self, env: Any) -> None:
        """Limits, time step and the two coefficients of the angular acceleration."""
        self._max_torque, self._max_speed, self._dt = env.max_torque, env.max_speed, env.dt
        self._gravity_term = 3 * env.g / (2 * env.l)  # times sin(theta)
        self._torque_term = 3.0 / (env.m * env.l**2)  # times u

    def advance(self, actions: np.ndarray) -> Step:
        """One step of every slot; the reward is minus the cost of the state it left."""
        theta, theta_dot = self.state
        u = np.minimum(np.maximum(actions[:, 0], -self._max_torque), self._max_torque)
        normalized = ((theta + np.pi) % (2 * np.pi)) - np.pi
        angle_sq, speed_sq = pow2(np.stack((normalized, theta_dot)))
        costs = angle_sq + 0.1 * speed_sq + 0.001 * pow2(u)
        acceleration = self._gravity_term * np.sin(theta) + self._torque_term * u
        new_theta_dot = np.minimum(
            np.maximum(theta_dot + acceleration * self._dt, -self._max_speed), self._max_speed
        )
        new_theta = theta + new_theta_dot * self._dt
        self.state = np.stack((new_theta, new_theta_dot))
        obs = np.stack((np.cos(new_theta), np.sin(new_theta), new_theta_dot), axis=1)
        return obs.astype(np.float32), -costs, np.zeros(len(u), dtype=bool)
