"""Environment specs: resolve an id (or `module:Id`), check its spaces, make instances.

Policies need a flat `Box` observation of at least one value and a `Discrete` or bounded `Box`
action; anything else is refused with a `UsageError` naming the env and the space.
"""

import importlib
import logging
import sys
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from evolve.errors import UsageError, install_hint

HISTORY_DEPENDENT = frozenset({"gymnasium.envs.box2d.bipedal_walker:BipedalWalker"})
"""Entry points of envs whose episodes depend on what the same instance played before (the
BipedalWalker keeps its Box2D world across `reset`, and an episode from `reset(seed=s)` differs
after other episodes; openai/gym#2390): evolve makes a fresh one for every episode."""


@dataclass(frozen=True)
class EnvInfo:
    """What the rest of evolve needs to know about an environment."""

    id: str
    observation_space: gym.spaces.Box
    action_space: gym.spaces.Space[Any]
    reward_threshold: float | None
    max_episode_steps: int | None
    kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def obs_dim(self) -> int:
        """Length of the flat observation."""
        return int(self.observation_space.shape[0])

    @property
    def entry_point(self) -> object:
        """What gymnasium registered the env with (a `module:Class` string, or a callable)."""
        return gym.spec(registry_id(self.id)).entry_point

    @property
    def reusable(self) -> bool:
        """Whether an instance gives the same episode for a seed whatever it played before."""
        return str(self.entry_point) not in HISTORY_DEPENDENT


_LOG = logging.getLogger(__name__)
_MUJOCO_WARNED: set[str] = set()


def _mujoco_warning(message: str) -> None:
    """MuJoCo's warnings go to the log once each, instead of to stderr and `MUJOCO_LOG.TXT`."""
    if message not in _MUJOCO_WARNED:
        _MUJOCO_WARNED.add(message)
        _LOG.warning("MuJoCo: %s", message.strip())


def uses_mujoco(env_id: str) -> bool:
    """Whether a registered env is one of gymnasium's MuJoCo envs (nothing is imported)."""
    try:
        return "mujoco" in str(gym.spec(registry_id(env_id)).entry_point)
    except gym.error.Error:
        return False


def _route_mujoco_warnings(env_id: str) -> None:
    """Before a MuJoCo env is made, route MuJoCo's C-level warnings to the log.

    gymnasium 1.x's HalfCheetah model uses a compiler attribute that recent MuJoCo deprecates,
    and MuJoCo would print that, and write it into `MUJOCO_LOG.TXT` in the current directory,
    for every env made.
    """
    if not uses_mujoco(env_id):
        return
    mujoco = importlib.import_module("mujoco")
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_mujoco_warning)


EXTRAS = {"Box2D": ("Box2D", "box2d"), "mujoco": ("MuJoCo", "mujoco")}
"""Modules some gymnasium envs need -> (what they are, the evolve extra that installs them)."""


def _missing_extra(exc: BaseException) -> UsageError | None:
    """The install hint for an env that failed to be made because an extra is not installed.

    gymnasium reports a missing Box2D or MuJoCo as `DependencyNotInstalled` raised from the
    `ModuleNotFoundError` (evolve imports `mujoco` itself, which raises the latter directly):
    the module is found along the chain of causes, whichever it is.
    """
    cause: BaseException | None = exc
    while cause is not None:
        if isinstance(cause, ModuleNotFoundError) and cause.name:
            top = cause.name.split(".")[0]
            if top in EXTRAS:
                what, extra = EXTRAS[top]
                return UsageError(f"{what} is not installed: {install_hint(extra)}")
        cause = cause.__cause__ or cause.__context__
    return None


def registry_id(env_id: str) -> str:
    """The id gymnasium registered: `module:Id` -> `Id`."""
    return env_id.split(":", 1)[-1]


def import_module(module: str) -> None:
    """Import a module that registers envs; `UsageError` if it cannot be imported."""
    try:
        importlib.import_module(module)
    except Exception as exc:
        raise UsageError(f"cannot import module {module!r}: {exc}") from exc


def import_env_module(env_id: str) -> None:
    """Import the `module` of a `module:Id` env id, so that it can register its envs."""
    if ":" in env_id:
        import_module(env_id.split(":", 1)[0])


def check_saved_env(env_id: str, run: str, saved: str = "run") -> None:
    """Refuse a saved run's (or policy file's) `module:Id` env whose module is not imported.

    A run directory is data: a planted `config.toml` naming `payload:CartPole-v1` beside a
    planted `payload.py` must not run it. Its module is imported only when the user names it
    (`--env-module MODULE`, or `import MODULE` before the Python call); one already imported
    runs nothing new.
    """
    module = env_id.split(":", 1)[0] if ":" in env_id else None
    if module is not None and module not in sys.modules:
        raise UsageError(
            f"{saved} {run}: its env {env_id} needs module {module!r}, which evolve imports only "
            f"when you name it: add --env-module {module} (in Python: import {module} first)"
        )


def _check_spaces(obs: gym.spaces.Space[Any], act: gym.spaces.Space[Any]) -> gym.spaces.Box:
    """The observation space, once both spaces are found supported."""
    if not (isinstance(obs, gym.spaces.Box) and len(obs.shape) == 1):
        raise UsageError(f"observation space {obs} is not supported (need a flat Box)")
    if obs.shape[0] == 0:
        raise UsageError(
            f"observation space {obs} is not supported (it has no values: a policy needs one)"
        )
    if isinstance(act, gym.spaces.Discrete):
        return obs
    if isinstance(act, gym.spaces.Box) and len(act.shape) == 1:
        if np.all(np.isfinite(act.low)) and np.all(np.isfinite(act.high)):
            return obs
        raise UsageError(f"action space {act} is not supported (Box bounds must be finite)")
    raise UsageError(f"action space {act} is not supported (need Discrete or a flat Box)")


def describe(env_id: str, kwargs: dict[str, Any] | None = None) -> EnvInfo:
    """Resolve and check an env; raises `UsageError` for unknown ids and unsupported spaces."""
    import_env_module(env_id)
    try:
        spec = gym.spec(registry_id(env_id))
    except gym.error.Error as exc:
        raise UsageError(str(exc)) from exc
    kwargs = dict(kwargs or {})
    try:
        _route_mujoco_warnings(env_id)
        env = gym.make(env_id, disable_env_checker=True, **kwargs)
    except Exception as exc:
        missing = _missing_extra(exc)
        if missing is not None:
            raise missing from exc
        if isinstance(exc, gym.error.Error):
            raise UsageError(str(exc)) from exc
        if isinstance(exc, (TypeError, ValueError)):
            raise UsageError(f"bad env keyword arguments {kwargs}: {exc}") from exc
        raise
    try:
        obs_space = _check_spaces(env.observation_space, env.action_space)
        return EnvInfo(
            id=env_id,
            observation_space=obs_space,
            action_space=env.action_space,
            reward_threshold=spec.reward_threshold,
            max_episode_steps=spec.max_episode_steps,
            kwargs=kwargs,
        )
    finally:
        env.close()


def make(info: EnvInfo, max_episode_steps: int) -> gym.Env[Any, Any]:
    """A single env with the given time limit (gymnasium's checker off: evolve checks values itself)."""
    _route_mujoco_warnings(info.id)
    return gym.make(
        info.id, max_episode_steps=max_episode_steps, disable_env_checker=True, **info.kwargs
    )
