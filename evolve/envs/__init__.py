"""Environments: what evolve knows of an env (`spec`), and many episodes stepped together (`lockstep`)."""

from evolve.envs.spec import (
    EnvInfo,
    check_saved_env,
    describe,
    import_env_module,
    import_module,
    make,
    registry_id,
)

__all__ = [
    "EnvInfo",
    "check_saved_env",
    "describe",
    "import_env_module",
    "import_module",
    "make",
    "registry_id",
]
