"""Run directories: every file name, readable unique names, creation, finding an existing run.

A run directory `populations/NAME/` holds `config.toml` (the resolved config), `history.csv`
(one row per generation), `champion.evolve`, `checkpoints/gen-NNNNNN.evolve`, `run.log`, `run.lock`
(the writer's lock, `evolve.core.lock`), and any files its algorithm records
(`Algorithm.record_files`, e.g. NEAT's `species.csv`).
"""

import re
import time
from pathlib import Path

from evolve.errors import ArgumentError, UsageError

CONFIG_FILE = "config.toml"
HISTORY_FILE = "history.csv"
CHAMPION_FILE = "champion.evolve"
CHECKPOINTS = "checkpoints"
LOG_FILE = "run.log"
LOCK_FILE = "run.lock"


NAME_RULE = "letters, digits, '.', '_' and '-', at most 200, not starting with '.' or '-'"
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._-]{0,199}")


def check_name(name: object) -> str:
    """`name` if it is a safe run name (`NAME_RULE`); `ArgumentError` (a `UsageError`) otherwise.

    >>> check_name("cartpole-v1-ga-s0-20261214-101500")
    'cartpole-v1-ga-s0-20261214-101500'
    """
    if not (isinstance(name, str) and _NAME.fullmatch(name)):
        raise ArgumentError("name", name, f"a run name is {NAME_RULE}")
    return name


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9.-]+", "-", text.lower()).strip("-.") or "x"


def default_name(env_id: str, algorithm: str, seed: int) -> str:
    """`cartpole-v1-ga-s0-20261214-101500`: env, algorithm, seed and start time, a safe name.

    >>> default_name("mymod:My/Env-v2", "ga", 3).startswith("my-env-v2-ga-s3-")
    True
    """
    env = _slug(env_id.split(":")[-1])
    return f"{env}-{_slug(algorithm)}-s{seed}-{time.strftime('%Y%m%d-%H%M%S')}"


def create(parent: Path, name: str | None, default: str) -> Path:
    """Make a new run directory; an explicit name must be free, a default one is made unique."""
    if name is not None:
        check_name(name)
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
    """An existing run directory, or a `UsageError` naming what is missing.

    `name` is a run's name in `parent`, or a path to its directory (it holds a `/`), such as
    the `populations/NAME` that `evolve run` prints.

    >>> find(Path("populations"), "populations/x-ga-s0")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    evolve.errors.UsageError: no run 'x-ga-s0' in populations (no populations/x-ga-s0/config.toml)
    """
    path = Path(name) if "/" in name else parent / name
    parent, name = path.parent, path.name
    if not (path / CONFIG_FILE).is_file():
        raise UsageError(f"no run {name!r} in {parent} (no {path / CONFIG_FILE})")
    return path
