"""Rendering without a display: SDL's dummy drivers for pygame, an OpenGL backend for MuJoCo.

gymnasium's classic-control and Box2D envs draw with pygame, which SDL's dummy video and audio
drivers run headless. Its MuJoCo envs draw with OpenGL through the backend that `MUJOCO_GL`
names (`glfw`, `egl` or `osmesa`): gymnasium reads it when the renderer is made, `mujoco` when
it is imported. Unset, gymnasium tries GLFW first, and without a display GLFW only warns: no
context is made, and MuJoCo fails later (`FatalError: an OpenGL platform library has not been
loaded`). So for a MuJoCo env on Linux with neither `DISPLAY` nor `WAYLAND_DISPLAY`, evolve tries
EGL, then OSMesa, and sets `MUJOCO_GL` to the first that makes a context, before mujoco is
imported. Each try runs in a child process: a failed one would bind PyOpenGL's platform for good
and leave half-made contexts whose destructors print tracebacks. A `MUJOCO_GL` of the user's own
is never changed, only tried the same way, so that one that cannot work here is one line.
"""

import functools
import os
import subprocess
import sys

from evolve.envs.spec import uses_mujoco
from evolve.errors import UsageError

BACKENDS = ("glfw", "egl", "osmesa")
"""The values of `MUJOCO_GL` gymnasium's MuJoCo renderer takes."""
HEADLESS = ("egl", "osmesa")
"""The backends tried, in this order, when there is no display."""
NEEDS = {
    "glfw": "a display and GLFW (Debian/Ubuntu: apt-get install libglfw3)",
    "egl": "EGL (Debian/Ubuntu: apt-get install libegl1)",
    "osmesa": "OSMesa (Debian/Ubuntu: apt-get install libosmesa6)",
}
"""What each backend needs, and the package that provides it."""
NO_MUJOCO = 3
"""The try's exit code when mujoco itself cannot be imported (the env's own error says so)."""

_TRY = f"""
import importlib, os, sys, warnings
try:
    import mujoco
except ImportError:
    os._exit({NO_MUJOCO})
warnings.simplefilter("error")  # GLFW reports a failure as a warning
try:
    context = importlib.import_module("mujoco." + sys.argv[1]).GLContext(8, 8)
    context.make_current()
    context.free()
except Exception as exc:
    print(f"{{type(exc).__name__}}: {{exc}}", flush=True)
    os._exit(1)  # no destructors of half-made contexts
"""


def prepare(env_id: str) -> None:
    """Make rendering `env_id` work headless; call before the env (or mujoco) is imported.

    Raises:
        UsageError: a MuJoCo env, and no OpenGL backend can make a context here.
    """
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    if uses_mujoco(env_id):
        _choose_mujoco_gl(env_id)


@functools.cache
def _try(backend: str) -> tuple[int, str]:
    """Whether `backend` makes an OpenGL context, in a child process: (exit code, problem)."""
    env = {**os.environ, "MUJOCO_GL": backend}
    try:
        done = subprocess.run(
            [sys.executable, "-c", _TRY, backend],
            env=env,
            capture_output=True,
            text=True,
            timeout=60,
        )
    except subprocess.TimeoutExpired:
        return 1, "no context within 60 s"
    lines = (done.stdout.strip() or done.stderr.strip() or f"exit {done.returncode}").splitlines()
    return done.returncode, lines[-1][:160]


def _choose_mujoco_gl(env_id: str) -> None:
    """Check the user's `MUJOCO_GL`, or without a display set it to a headless one that works."""
    own = os.environ.get("MUJOCO_GL")
    if own is not None:
        _check_own(env_id, own)
        return
    if sys.platform != "linux" or os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return  # gymnasium's own choice (GLFW) works with a display
    problems = []
    for backend in HEADLESS:
        code, problem = _try(backend)
        if code == NO_MUJOCO:
            return  # making the env says which extra to install
        if code == 0:
            os.environ["MUJOCO_GL"] = backend
            return
        problems.append(f"{backend}: {problem}")
    raise UsageError(
        f"{env_id} renders with OpenGL, there is no display (DISPLAY, WAYLAND_DISPLAY unset) and "
        f"no headless backend works here ({'; '.join(problems)}): install {NEEDS['egl']} or "
        f"{NEEDS['osmesa']}, or set MUJOCO_GL"
    )


def _check_own(env_id: str, own: str) -> None:
    """A `UsageError` unless the user's `MUJOCO_GL` is a backend that makes a context here."""
    if own not in BACKENDS:
        raise UsageError(
            f"MUJOCO_GL={own}: gymnasium's MuJoCo renderer takes {', '.join(BACKENDS)}"
        )
    code, problem = _try(own)
    if code not in (0, NO_MUJOCO):
        raise UsageError(
            f"MUJOCO_GL={own} cannot render {env_id} here ({problem}): it needs {NEEDS[own]}; "
            "or unset MUJOCO_GL for evolve to choose"
        )
