"""Whether a run's population can fit in memory, checked before its directory is made.

An impossible configuration (a population of 150 policies of 10^10 parameters) would otherwise
make a run directory and then fail with MemoryError, or have its workers killed by the kernel.
The algorithm estimates what its state and a generation's candidates take (`memory_bytes`), and
their lockstep rollouts take about `slot_bytes` per (candidate, episode) slot; a run needing more
than the memory available now (Linux's MemAvailable, else the physical memory) is refused with
one line.
"""

import os
from pathlib import Path

from evolve.config import Config
from evolve.core import selected
from evolve.envs import EnvInfo, checks
from evolve.errors import UsageError

GIB = 2**30


def slot_bytes(cfg: Config, info: EnvInfo) -> int:
    """Roughly what one episode of a rollout holds.

    Its observations (thrice in the space's dtype, float32 or float64: the grid, the env's
    answer, a copy), each hidden layer's activations (float32, twice) and the rollout's
    bookkeeping.
    """
    width = checks.observation_dtype(info.observation_space).itemsize
    return 3 * width * info.obs_dim + 8 * sum(cfg.policy.hidden) + 64


def available_bytes() -> int:
    """Memory available for new processes: MemAvailable on Linux, else the physical memory."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def check_fits(cfg: Config, info: EnvInfo, available: int | None = None) -> None:
    """`UsageError` if the run's population would not fit in `available` bytes (default: now)."""
    cls = selected.algorithm_class(cfg)
    n_params = int(getattr(selected.representation(cfg, info), "n_params", 0))
    slots = (cls.population_size(cfg.algorithm, n_params) + 1) * cfg.evaluation.episodes
    needed = cls.memory_bytes(cfg.algorithm, n_params) + slots * slot_bytes(cfg, info)
    available = available_bytes() if available is None else available
    if needed > available:
        raise UsageError(
            f"run.algorithm = {cfg.run.algorithm!r}: its population and state need about "
            f"{needed / GIB:,.1f} GiB (policies of {n_params:,} parameters), more than the "
            f"{available / GIB:,.1f} GiB of memory available; use a smaller population or policy"
        )
