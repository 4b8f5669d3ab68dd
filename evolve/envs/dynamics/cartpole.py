"""CartPole-v1 (and its registered variants): Euler integration of the cart and pole, in place.

Gymnasium's `CartPoleEnv.step` on numpy float64 scalars, applied to `(n,)` rows of the state with
`out=` buffers: the same operations in the same order, so the same bits. x's and theta's position,
velocity and limit updates are done as one `(2, n)` operation each. Rewards are constants: 1.0 a
step, or with `sutton_barto_reward` 0.0 a step and -1.0 on the terminating one.
"""

from typing import Any

import numpy as np

from evolve.envs.dynamics.base import Dynamics, Step


class CartPoleDynamics(Dynamics):
    """`gymnasium.envs.classic_control.cartpole:CartPoleEnv`, all slots in lockstep."""

    ENTRY_POINT = "gymnasium.envs.classic_control.cartpole:CartPoleEnv"
    PARAMETERS = frozenset({"sutton_barto_reward"})

    def configure(self, env: Any) -> None:
        """The constants of the env's equations, and which reward it gives."""
        self._sutton_barto = bool(env._sutton_barto_reward)
        self._limits = np.array([[env.x_threshold], [env.theta_threshold_radians]])

    def reset(self, seeds: Any) -> np.ndarray:
        """Start the slots, and size the work buffers for them."""
        obs = super().reset(seeds)
        self._size(len(seeds))
        return obs

    def keep(self, mask: np.ndarray) -> None:
        """Drop slots; the buffers shrink with them."""
        super().keep(mask)
        self._size(self.state.shape[1])

    def _size(self, n: int) -> None:
        self._force, self._cos, self._sin, self._temp, self._scratch = np.empty((5, n))
        self._acc = np.empty((2, n))  # x's and theta's accelerations
        self._pair = np.empty((2, n))
        self._beyond = np.empty((2, n), dtype=bool)
        self._obs = np.empty((n, 4), dtype=np.float32)

    def advance(self, actions: np.ndarray) -> Step:
        """One Euler step of every slot (`actions`: 0 pushes left, 1 right)."""
        e, s = self._constants, self.state
        force, cos, sin, temp, scratch, acc = (
            self._force,
            self._cos,
            self._sin,
            self._temp,
            self._scratch,
            self._acc,
        )
        theta, theta_dot = s[2], s[3]
        # force = force_mag if action == 1 else -force_mag
        np.copyto(force, e.force_mag)
        np.negative(force, out=force, where=actions != 1)
        np.cos(theta, out=cos)
        np.sin(theta, out=sin)
        # temp = (force + polemass_length * theta_dot**2 * sin) / total_mass
        np.square(theta_dot, out=temp)
        np.multiply(e.polemass_length, temp, out=temp)
        np.multiply(temp, sin, out=temp)
        np.add(force, temp, out=temp)
        np.divide(temp, e.total_mass, out=temp)
        # thetaacc = (gravity * sin - cos * temp) / (length * (4/3 - masspole * cos**2 / total_mass))
        thetaacc, xacc = acc[1], acc[0]
        np.multiply(e.gravity, sin, out=thetaacc)
        np.multiply(cos, temp, out=scratch)
        np.subtract(thetaacc, scratch, out=thetaacc)
        np.square(cos, out=scratch)
        np.multiply(e.masspole, scratch, out=scratch)
        np.divide(scratch, e.total_mass, out=scratch)
        np.subtract(4.0 / 3.0, scratch, out=scratch)
        np.multiply(e.length, scratch, out=scratch)
        np.divide(thetaacc, scratch, out=thetaacc)
        # xacc = temp - polemass_length * thetaacc * cos / total_mass
        np.multiply(e.polemass_length, thetaacc, out=xacc)
        np.multiply(xacc, cos, out=xacc)
        np.divide(xacc, e.total_mass, out=xacc)
        np.subtract(temp, xacc, out=xacc)
        # Euler: positions from the old velocities, then velocities from the accelerations.
        positions, velocities = s[0::2], s[1::2]
        np.multiply(e.tau, velocities, out=self._pair)
        np.add(positions, self._pair, out=positions)
        np.multiply(e.tau, acc, out=acc)
        np.add(velocities, acc, out=velocities)
        # |x| > x_threshold is exactly (x < -x_threshold) | (x > x_threshold), and so for theta.
        np.abs(positions, out=self._pair)
        np.greater(self._pair, self._limits, out=self._beyond)
        terminated = self._beyond[0] | self._beyond[1]
        if self._sutton_barto:  # -1.0 on the terminating step, else 0.0
            rewards = np.where(terminated, -1.0, 0.0)
        else:
            rewards = np.ones(terminated.shape)
        np.copyto(self._obs, s.T, casting="same_kind")
        return self._obs, rewards, terminated
