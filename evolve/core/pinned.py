"""What a run's results depend on: its resolved config, but for the keys a resume may change.

Every checkpoint records it (`record`); a resume compares the run's `config.toml` with the
record of the checkpoint it resumes from and refuses any difference (`check`), naming the key and
both values, so an edited `config.toml` can never make a hybrid run. What plays the champion
(`evaluate`, `replay`, `load_run(...).champion()`) compares it with the newest checkpoint's
record the same way, so it never plays the champion under another config. `CHANGEABLE` is what results
do not depend on: where and how the generations are evaluated (workers, backend, Ray address,
chunking, chunk timeout, retries), how often checkpoints are written and kept, and the generation
limit (`resume --generations`). Checkpoints written before the record existed resume unchecked.
"""

import json
import tomllib
from pathlib import Path
from typing import Any

from evolve.config import Config, dumps
from evolve.config.sections import show
from evolve.core.rundir import CONFIG_FILE
from evolve.errors import UsageError

CHANGEABLE = (
    "run.generations",
    "run.checkpoint_every",
    "run.keep_checkpoints",
    "evaluation.backend",
    "evaluation.ray_address",
    "evaluation.workers",
    "evaluation.chunks_per_worker",
    "evaluation.chunk_timeout",
    "evaluation.retries",
)


def record(config: Config) -> dict[str, Any]:
    """The config's values by `section.key`, as `config.toml` and JSON hold them, but `CHANGEABLE`."""
    table = tomllib.loads(dumps(config))
    flat = {f"{name}.{key}": value for name, body in table.items() for key, value in body.items()}
    return json.loads(json.dumps({k: v for k, v in flat.items() if k not in CHANGEABLE}))


def check(recorded: dict[str, Any], current: dict[str, Any], run_dir: Path, source: Path) -> None:
    """`UsageError` naming the first key whose value differs from the record of a checkpoint.

    A key only `current` has is one added since the checkpoint was written: not a change.
    """
    for key in [*current, *(k for k in recorded if k not in current)]:
        if key in recorded and recorded[key] != current.get(key):
            now = show(current[key]) if key in current else "(not set)"
            raise UsageError(
                f"{run_dir / CONFIG_FILE}: {key} = {now}, but run {run_dir.name} was made with "
                f"{key} = {show(recorded[key])} (checkpoint {source.name}); only "
                f"{', '.join(CHANGEABLE)} may change in it"
            )
