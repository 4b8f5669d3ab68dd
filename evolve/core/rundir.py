"""Run directories: every file name, readable unique names, creation, finding an existing run.

A run directory `populations/NAME/` holds `config.toml` (the resolved config), `history.csv`
(one row per generation), `champion.evolve`, `checkpoints/gen-NNNNNN.evolve`, `run.log`, `run.lock`
(the writer's lock, `evolve.core.lock`), and any files its algorithm records
(`Algorithm.record_files`, e.g. NEAT's `species.csv`).
"""

import re
import time
from pathlib import Path

from evolve.errors import UsageError

CONFIG_FILE = "config.toml"
HISTORY_FILE = "history.csv"
CHAMPION_FILE = "champion.evolve"
CHECKPOINTS = "checkpoints"
LOG_FILE = "run.log"
LOCK_FILE = "run.lock"


def default_name(env_id: str, algorithm: str, seed: int) -> str:
    """`cartpole-v1-ga-s0-20261214-101500`: env, algorithm, seed and start time.

    >>> default_name("mymod:My/Env-v2", "ga", 3).startswith("my-env-v2-ga-s3-")
    True
    """
    env = re.sub(r"[^a-z0-9.-]+", "-", env_id.split(":")[-1].lower()).strip("-")
    return f"{env}-{algorithm}-s{seed}-{time.strftime('%Y%m%d-%H%M%S')}"


def create(parent: Path, name: str | None, default: str) -> Path:
    """Make a new run directory; an explicit name must be free, a default one is made unique."""
    if name is not None and (not name or "/" in name or name.startswith(".")):
        raise UsageError(f"--name {name!r}: must be a plain directory name")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        if name is not None:
            path = parent / name
            try:
                path.mkdir()
            except FileExistsError as exc:
                raise UsageError(f"run {name!r} already exists in {parent}") from exc
            return path
        for suffix in ("", *(f"-{i}" for i in range(2, 1000))):
            path = parent / f"{default}{suffix}"
            try:
                path.mkdir()
                return path
            except FileExistsError:
                continue
    except OSError as exc:
        raise UsageError(f"cannot create a run directory in {parent}: {exc.strerror}") from exc
    raise UsageError(f"cannot find a free run name like {default!r} in {parent}")


def find(parent: Path, name: str) -> Path:
    """An existing run directory, or a `UsageError` naming what is missing."""
    path = parent / name
    if not (path / CONFIG_FILE).is_file():
        raise UsageError(f"no run {name!r} in {parent} (no {path / CONFIG_FILE})")
    return path
