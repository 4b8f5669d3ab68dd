"""Acrobot-v1: the two-link pendulum's equations of motion, integrated by one RK4 step of `dt`.

Gymnasium's `AcrobotEnv.step` ("book" dynamics, no torque noise) on `(n,)` rows instead of numpy
scalars: the derivative's terms are its own expressions with its constants folded exactly as Python
folds them (left to right), the squares of numpy values are `pow2`, and RK4's stages combine as
`y + dt/2 * k` and `y + dt/6 * (k1 + 2 k2 + 2 k3 + k4)`. The angles are then wrapped into
[-pi, pi] by whole turns, the velocities clipped to their maxima, exactly as `wrap` and `bound` do.
The reset state is float32 (the env draws it so); the first step promotes it to float64, as the
env's `np.append` of the torque does.
"""

from math import pi
from typing import Any

import numpy as np

from evolve.envs.dynamics.base import Dynamics, Step
from evolve.envs.dynamics.powers import pow2


class AcrobotDynamics(Dynamics):
    """`gymnasium.envs.classic_control.acrobot:AcrobotEnv`, all slots in lockstep."""

    ENTRY_POINT = "gymnasium.envs.classic_control.acrobot:AcrobotEnv"

    def configure(self, env: Any) -> None:
        """Torques, time step and velocity limits; the equations' constants, folded as Python does."""
        self._torques = np.asarray(env.AVAIL_TORQUE, dtype=np.float64)
        self._dt = env.dt
        self._max_vel = np.array([[env.MAX_VEL_1], [env.MAX_VEL_2]])
        m1, m2 = env.LINK_MASS_1, env.LINK_MASS_2
        l1, lc1, lc2 = env.LINK_LENGTH_1, env.LINK_COM_POS_1, env.LINK_COM_POS_2
        i1 = i2 = env.LINK_MOI
        g = 9.8
        self._m2, self._i1, self._i2 = m2, i1, i2
        self._d1_first = (
            m1 * lc1**2
        )  # d1 = d1_first + m2 * (d1_inner + d1_cos * cos(theta2)) + I1 + I2
        self._d1_inner, self._d1_cos = l1**2 + lc2**2, 2 * l1 * lc2
        self._d2_inner, self._d2_cos = lc2**2, l1 * lc2  # d2 = m2 * (d2_inner + d2_cos * cos) + I2
        self._phi2_scale = m2 * lc2 * g
        self._phi1_square = -m2 * l1 * lc2  # times dtheta2**2 * sin(theta2)
        self._phi1_cross = 2 * m2 * l1 * lc2  # times dtheta2 * dtheta1 * sin(theta2)
        self._phi1_gravity = (m1 * lc1 + m2 * l1) * g  # times cos(theta1 - pi / 2)
        self._dd2_square = m2 * l1 * lc2  # times dtheta1**2 * sin(theta2)
        self._dd2_inertia = m2 * lc2**2 + i2  # minus d2**2 / d1: ddtheta2's denominator

    def _derivatives(self, s: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """d/dt of (theta1, theta2, dtheta1, dtheta2) for every slot, `(4, n)`."""
        theta1, theta2, dtheta1, dtheta2 = s
        cos2, sin2 = np.cos(theta2), np.sin(theta2)
        d1 = (
            self._d1_first + self._m2 * (self._d1_inner + self._d1_cos * cos2) + self._i1 + self._i2
        )
        d2 = self._m2 * (self._d2_inner + self._d2_cos * cos2) + self._i2
        dtheta2_sq, dtheta1_sq, d2_sq = pow2(np.stack((dtheta2, dtheta1, d2)))
        phi2 = self._phi2_scale * np.cos(theta1 + theta2 - pi / 2.0)
        phi1 = (
            self._phi1_square * dtheta2_sq * sin2
            - self._phi1_cross * dtheta2 * dtheta1 * sin2
            + self._phi1_gravity * np.cos(theta1 - pi / 2)
            + phi2
        )
        ddtheta2 = (torque + d2 / d1 * phi1 - self._dd2_square * dtheta1_sq * sin2 - phi2) / (
            self._dd2_inertia - d2_sq / d1
        )
        ddtheta1 = -(d2 * ddtheta2 + phi1) / d1
        return np.stack((dtheta1, dtheta2, ddtheta1, ddtheta2))

    def advance(self, actions: np.ndarray) -> Step:
        """One RK4 step of `dt` with each slot's torque, then wrapping and clipping."""
        torque = self._torques[actions]
        y = self.state.astype(np.float64)
        dt = self._dt - 0  # the env integrates over t = [0, dt]
        half = dt / 2.0
        k1 = self._derivatives(y, torque)
        k2 = self._derivatives(y + half * k1, torque)
        k3 = self._derivatives(y + half * k2, torque)
        k4 = self._derivatives(y + dt * k3, torque)
        s = y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        angles = s[:2]
        turn = pi - -pi
        while (above := angles > pi).any():
            np.subtract(angles, turn, out=angles, where=above)
        while (below := angles < -pi).any():
            np.add(angles, turn, out=angles, where=below)
        np.minimum(np.maximum(s[2:], -self._max_vel), self._max_vel, out=s[2:])
        self.state = s
        cos1, sin1, cos2, sin2 = np.cos(s[0]), np.sin(s[0]), np.cos(s[1]), np.sin(s[1])
        terminated = -cos1 - np.cos(s[1] + s[0]) > 1.0
        rewards = np.where(terminated, 0.0, -1.0)
        obs = np.stack((cos1, sin1, cos2, sin2, s[2], s[3]), axis=1).astype(np.float32)
        return obs, rewards, terminated
