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

import numpy as np

from evolve.envs.dynamics.base import Dynamics, Step


class MountainCarDynamics(Dynamics):
    """`gymnasium.envs.classic_control.mountain_car:MountainCarEnv`, all slots in lockstep."""

    ENTRY_POINT = "gymnasium.envs.classic_control.mountain_car:MountainCarEnv"
    PARAMETERS = frozenset({"goal_velocity"})

    def advance(self, actions: np.ndarray) -> Step:
        """Push left (0), not at all (1) or right (2), then move; the left wall stops the car."""
        e = self._constants
        position, velocity = self.state
        velocity = velocity + ((actions - 1) * e.force + np.cos(3 * position) * (-e.gravity))
        velocity = np.minimum(np.maximum(velocity, -e.max_speed), e.max_speed)
        position = np.minimum(np.maximum(position + velocity, e.min_position), e.max_position)
        velocity[(position == e.min_position) & (velocity < 0)] = 0
        terminated = (position >= e.goal_position) & (velocity >= e.goal_velocity)
        self.state = np.stack((position, velocity))
        return self.state.T.astype(np.float32), np.full(len(actions), -1.0), terminated


class ContinuousMountainCarDynamics(Dynamics):
    """`...continuous_mountain_car:Continuous_MountainCarEnv`, all slots in lockstep."""

    ENTRY_POINT = "gymnasium.envs.classic_control.continuous_mountain_car:Continuous_MountainCarEnv"
    PARAMETERS = frozenset({"goal_velocity"})

    def advance(self, actions: np.ndarray) -> Step:
        """Apply each slot's force (its float32 action, bounded), then move; reward at the goal.

        The branches of the env's `if`s that are rare (an action outside its bounds, the goal)
        are computed only when some slot takes them.
        """
        e = self._constants
        action = actions[:, 0]
        position, velocity = self.state  # float64 on the first step, float32 after
        precision = self.state.dtype.type
        slope = 0.0025 * np.cos(3 * position, dtype=np.float64)  # math.cos of the value
        change = np.subtract(action * e.power, slope, dtype=np.float32)  # float32 arithmetic
        if action.min() < e.min_action or action.max() > e.max_action:
            # There the force is the bound, a Python float, and the arithmetic float64.
            replaced = (action < e.min_action) | (action > e.max_action)
            bound_force = np.clip(action, e.min_action, e.max_action).astype(np.float64)
            change = np.where(replaced, bound_force * e.power - slope, change)
        unbounded = velocity + change.astype(precision, copy=False)  # the env's `velocity +=`
        # Clipping to the bound cast to the state's precision, as the bound meets it.
        velocity = np.minimum(np.maximum(unbounded, -e.max_speed), e.max_speed)
        position = np.minimum(np.maximum(position + velocity, e.min_position), e.max_position)
        stopped = None
        if position.min() == e.min_position:
            stopped = (position == e.min_position) & (velocity < 0)
            velocity[stopped] = 0
        # math.pow(action, 2) * 0.1: the square of a float32 value is exact in float64, so `pow`
        # (accurate to within an ulp) returns exactly the product.
        wide = action.astype(np.float64)
        squared = wide * wide * 0.1
        if position.max() >= e.goal_position:
            terminated = position >= e.goal_position
            terminated &= self._reached_speed(unbounded, velocity, stopped)
            rewards = np.where(terminated, 100.0, 0.0) - squared
        else:
            terminated = np.zeros(len(action), dtype=bool)
            rewards = np.subtract(0.0, squared)
        self.state = np.empty((2, len(action)), dtype=np.float32)
        self.state[0], self.state[1] = position, velocity
        return self.state.T, rewards, terminated

    def _reached_speed(
        self, unbounded: np.ndarray, velocity: np.ndarray, stopped: np.ndarray | None
    ) -> np.ndarray:
        """`velocity >= goal_velocity` for each slot.

        Where the env clipped or stopped the velocity, it is a Python float and compares in
        float64.
        """
        e = self._constants
        fast, slow = unbounded > e.max_speed, unbounded < -e.max_speed
        return np.where(
            False if stopped is None else stopped,
            0 >= e.goal_velocity,
            np.where(
                fast,
                e.max_speed >= e.goal_velocity,
                np.where(slow, -e.max_speed >= e.goal_velocity, velocity >= e.goal_velocity),
            ),
        )
