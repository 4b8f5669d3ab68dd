"""What a run was made on: the libraries and CPU features its results depend on, beyond its config.

The same config and seed give the same results, bit for bit, on the same machine (any workers,
backend, chunking, resume). Between machines, the last bits of a forward pass or an env step can
differ where a numerical kernel does: numpy's kernels are chosen by the CPU's features (AVX-512 or
not: `exp`, `log`, `power` in float64; float32 `tanh` and `sin` have their own per-feature code),
the BLAS by its own CPU detection (OpenBLAS's core: a float32 matmul differs between its Haswell
and SkylakeX kernels), the C library's `pow` and `exp` by its version, and numpy's sums by its
version (numpy 2.3 changed them). Once one bit differs, evolution amplifies it.

`record()` is written into every checkpoint and champion; `differences` tells a resume where the
machine it runs on differs from the one a run was made on, in the fields that matter (`COMPARED`).
"""

import functools
import platform
from importlib import metadata
from typing import Any

from evolve.version import __version__

COMPARED = (
    "machine",
    "python",
    "libc",
    "numpy",
    "numpy_cpu_features",
    "blas",
    "gymnasium",
    "neat-python",
    "mujoco",
    "box2d",
)
"""The fields results depend on; `cpu` (the model) and `evolve` are recorded for the reader."""
ENGINES = ("mujoco", "box2d")
"""Physics engines, which only the envs built on them depend on."""


def keys_for(entry_point: object) -> tuple[str, ...]:
    """The `COMPARED` fields an env's results depend on: a gymnasium env only on its own engine.

    >>> "mujoco" in keys_for("gymnasium.envs.classic_control.cartpole:CartPoleEnv")
    False
    """
    if not isinstance(entry_point, str) or not entry_point.startswith("gymnasium.envs."):
        return COMPARED  # a user's env may use any engine
    unused = {e for e in ENGINES if not entry_point.startswith(f"gymnasium.envs.{e}")}
    return tuple(k for k in COMPARED if k not in unused)


def _version(distribution: str) -> str:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return "none"


def numpy_cpu_features() -> str:
    """The CPU features numpy's kernels dispatch on here, as `numpy.show_runtime` lists them."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:
        return "unknown"
    return " ".join(f for f in __cpu_dispatch__ if __cpu_features__.get(f))


AVX512_OFF = (
    "AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL "
    "AVX512_SPR X86_V4"
)
"""`NPY_DISABLE_CPU_FEATURES` that switches numpy's AVX-512 kernels off (numpy 2.0 to 2.4 names)."""


def numpy_avx512(features: str | None = None) -> bool:
    """Whether numpy runs AVX-512 kernels here (or on a machine whose `numpy_cpu_features` these are).

    >>> numpy_avx512("X86_V3 X86_V4 AVX512_ICL"), numpy_avx512("SSE42 AVX2 FMA3")
    (True, False)
    """
    found = (numpy_cpu_features() if features is None else features).split()
    return any(f.startswith("AVX512") or f == "X86_V4" for f in found)


def blas() -> str:
    """The BLAS numpy calls, its version and the CPU kernels it picked ("openblas 0.3.31 Haswell")."""
    import numpy  # noqa: F401  (loads the BLAS that threadpoolctl then finds)
    import threadpoolctl

    found = [
        " ".join(str(lib.get(k, "")) for k in ("internal_api", "version", "architecture")).strip()
        for lib in threadpoolctl.threadpool_info()
        if lib.get("user_api") == "blas"
    ]
    return "; ".join(sorted(found)) or "unknown"


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


@functools.cache
def record() -> dict[str, str]:
    """The record of the machine this process runs on (computed once)."""
    libc = " ".join(platform.libc_ver()).strip() or "unknown"
    return {
        "machine": platform.machine(),
        "cpu": _cpu_model(),
        "python": ".".join(platform.python_version_tuple()[:2]),
        "libc": libc,
        "numpy": _version("numpy"),
        "numpy_cpu_features": numpy_cpu_features(),
        "blas": blas(),
        "gymnasium": _version("gymnasium"),
        "neat-python": _version("neat-python"),
        "mujoco": _version("mujoco"),
        "box2d": _version("box2d"),
        "evolve": __version__,
    }


def differences(
    made_on: Any, here: dict[str, str] | None = None, keys: tuple[str, ...] = COMPARED
) -> list[str]:
    """Where `here` (default: this machine) differs from `made_on` in `keys`.

    Each difference reads `"numpy 2.3.5 -> 2.4.6"`; `["no record of it"]` when `made_on` is not
    a record.

    >>> differences({"numpy": "2.3.5", "blas": "openblas"}, {"numpy": "2.4.6", "blas": "openblas"})
    ['numpy 2.3.5 -> 2.4.6']
    """
    if not isinstance(made_on, dict):
        return ["no record of it"]
    here = record() if here is None else here
    return [
        f"{key} {made_on.get(key, '?')} -> {here.get(key, '?')}"
        for key in keys
        if (key in made_on or key in here) and made_on.get(key) != here.get(key)
    ]
