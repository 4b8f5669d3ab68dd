"""evolve's own lockstep dynamics for gymnasium's classic-control envs, bit-identical to theirs.

`dynamics_for(info)` finds the implementation for an env: by its registered entry point, for the
env ids gymnasium registers and any variant of them (other time limits, keyword arguments the
implementation follows, ids registered by users with the same entry point). A variant it does not
follow (an unknown keyword argument such as `render_mode`, a wrapper in the spec) gets None and a
reason: the env then runs as a loop of sub-envs.
"""

import gymnasium as gym

from evolve.envs.dynamics.acrobot import AcrobotDynamics
from evolve.envs.dynamics.base import Dynamics
from evolve.envs.dynamics.cartpole import CartPoleDynamics
from evolve.envs.dynamics.mountain_car import ContinuousMountainCarDynamics, MountainCarDynamics
from evolve.envs.dynamics.pendulum import PendulumDynamics
from evolve.envs.spec import EnvInfo, registry_id

__all__ = [
    "DYNAMICS",
    "AcrobotDynamics",
    "CartPoleDynamics",
    "ContinuousMountainCarDynamics",
    "Dynamics",
    "MountainCarDynamics",
    "PendulumDynamics",
    "dynamics_for",
]

DYNAMICS: dict[str, type[Dynamics]] = {
    cls.ENTRY_POINT: cls
    for cls in (
        CartPoleDynamics,
        AcrobotDynamics,
        MountainCarDynamics,
        ContinuousMountainCarDynamics,
        PendulumDynamics,
    )
}


def dynamics_for(info: EnvInfo) -> tuple[type[Dynamics] | None, str]:
    """The dynamics that reproduce this env, or None and why not ("" when none exist for it)."""
    spec = gym.spec(registry_id(info.id))
    cls = DYNAMICS.get(spec.entry_point) if isinstance(spec.entry_point, str) else None
    if cls is None:
        return None, ""
    if spec.additional_wrappers:
        return None, f"its spec adds wrappers ({spec.additional_wrappers})"
    unknown = sorted((set(spec.kwargs) | set(info.kwargs)) - cls.PARAMETERS)
    if unknown:
        return None, f"evolve's dynamics do not follow the keyword argument(s) {', '.join(unknown)}"
    return cls, ""
