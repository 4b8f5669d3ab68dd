"""The algorithms a config can name, as the config sees them: each one's section and resolution.

Which algorithms there are is the registry's to say (`evolve.core.registry`), and the registry
stands above the config, which cannot import it: the registry hands itself to `use` when it is
made (every import of evolve makes it first), and the config asks `algorithms()`. Nothing here
imports anything, so the CLI's parser stays fast.
"""

TYPE_CHECKING = False  # typing is not imported at start-up
if TYPE_CHECKING:
    from collections.abc import Mapping
    from typing import Any, Protocol

    from evolve.config.sources import Sources
    from evolve.envs import EnvInfo

    class Plugin(Protocol):
        """What a config needs of an algorithm (an `evolve.Algorithm` subclass keeps it)."""

        Settings: type[Any]
        config_defaults: Mapping[str, Mapping[str, Any]]
        starts: str
        mirrored_pairs: bool

        def resolve_config(
            self, settings: Any, config: Any, info: EnvInfo, sources: Sources | None
        ) -> Any:
            """Its settings resolved against the env and the rest of the resolved config."""


_registry: "Mapping[str, Plugin] | None" = None


def use(registry: "Mapping[str, Plugin]") -> None:
    """Read the algorithms from `registry` (the registry calls it once, when it is made)."""
    global _registry
    _registry = registry


def algorithms() -> "Mapping[str, Plugin]":
    """The registered algorithms by name (each class imported when first looked up)."""
    if _registry is None:
        raise RuntimeError("no algorithm registry: import evolve.core.registry first")
    return _registry
