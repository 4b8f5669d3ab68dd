"""MountainCar-v0 and MountainCarContinuous-v0: the car's velocity and position updates.

Both envs compute `cos(3 * position)` with `math.cos`, a Python float: here the float64 `np.cos`
of the same value. MountainCar's state stays float64. MountainCarContinuous keeps its state as
float32 after the first step, and mixes precisions on the way: an action inside [-1, 1] is the
float32 action itself, so `force * power - 0.0025 * cos(...)` is float32 arithmetic, with the
Python float cast to float32 (NEP 50's weak scalars); an action outside is replaced by a Python
float bound (`min`/`max`), and the same expression is float64. Clipped velocities and positions
become Python floats too; in the float32 state they are cast the same way when they meet it, and
the termination test compares the replaced values in float64, as the env does.
"""

from typing import Any

import numpy as np

from evolve.envs.dynamics.base import Dynamics, Step, pow2


class MountainCarDynamics(Dynamics):
    """`gymnasium.envs.classic_control.mountain_car:MountainCarEnv`, all slots in lockstep."""

    ENTRY_POINT = "gymnasium.envs.classic_control.mountain_car:MountainCarEnv"
    PARAMETERS = frozenset({"goal_velocity"})

    def configure(self, env: Any) -> None:
        """The car's constants and goal."""
        self._env_constants = env

    def advance(self, actions: np.ndarray) -> Step:
        """Push left (0), not at all (1) or right (2), then move; the left wall stops the car."""
        e = self._env_constants
        position, velocity = self.state
        velocity = velocity + ((actions - 1) * e.force + np.cos(3 * position) * (-e.gravity))
        velocity = np.clip(velocity, -e.max_speed, e.max_speed)
        position = np.clip(position + velocity, e.min_position, e.max_position)
        velocity[(position == e.min_position) & (velocity < 0)] = 0
        terminated = (position >= e.goal_position) & (velocity >= e.goal_velocity)
        self.state = np.stack((position, velocity))
        return self.state.T.astype(np.float32), np.full(len(actions), -1.0), terminated


class ContinuousMountainCarDynamics(Dynamics):
    """`...continuous_mountain_car:Continuous_MountainCarEnv`, all slots in lockstep."""

    ENTRY_POINT = "gymnasium.envs.classic_control.continuous_mountain_car:Continuous_MountainCarEnv"
    PARAMETERS = frozenset({"goal_velocity"})

    def configure(self, env: Any) -> None:
        """The car's constants and goal."""
        self._env_constants = env

    def advance(self, actions: np.ndarray) -> Step:
        """Apply each slot's force (its float32 action, bounded), then move; reward at the goal."""
        e = self._env_constants
        action = actions[:, 0]
        position, velocity = self.state  # float64 on the first step, float32 after
        precision = self.state.dtype.type
        replaced = (action < e.min_action) | (action > e.max_action)
        slope = 0.0025 * np.cos((3 * position).astype(np.float64))
        kept_force = action * e.power - slope.astype(np.float32)  # float32 arithmetic
        bound_force = np.clip(action, e.min_action, e.max_action).astype(np.float64) * e.power
        change = np.where(replaced, bound_force - slope, kept_force)  # the env's `velocity +=`
        velocity = velocity + change.astype(precision)
        fast, slow = velocity > e.max_speed, velocity < -e.max_speed
        velocity = np.where(
            fast, precision(e.max_speed), np.where(slow, -precision(e.max_speed), velocity)
        )
        position = position + velocity
        position = np.where(position > e.max_position, precision(e.max_position), position)
        position = np.where(position < e.min_position, precision(e.min_position), position)
        stopped = (position == e.min_position) & (velocity < 0)
        velocity = np.where(stopped, precision(0), velocity)
        # The goal velocity meets replaced velocities as the env's Python floats.
        reached_speed = np.where(
            stopped,
            0 >= e.goal_velocity,
            np.where(
                fast,
                e.max_speed >= e.goal_velocity,
                np.where(slow, -e.max_speed >= e.goal_velocity, velocity >= e.goal_velocity),
            ),
        )
        terminated = (position >= e.goal_position) & reached_speed
        rewards = np.where(terminated, 100.0, 0.0) - pow2(action.astype(np.float64)) * 0.1
        self.state = np.stack((position, velocity)).astype(np.float32)
        return self.state.T.copy(), rewards, terminated
