"""The algorithm registry: name -> class, each imported only when it is first looked up.

Config sections, `--algo` choices and the contract tests (`tests/conftest.py`) come from it. The
registry knows no algorithm of its own: the built-ins are declared by where they live, by the
package that stands on top of them all (`evolve/__init__.py`, which every import of evolve runs
first); an algorithm of your own is one call:

>>> import evolve
>>> evolve.register(MyAlgorithm)  # doctest: +SKIP

after which `--set run.algorithm=NAME` (or `evolve.make_config(overrides={"run.algorithm": NAME})`)
selects it, its `Settings` dataclass is its `[NAME]` config section, and its runs checkpoint and
resume like any other. The config, which stands below the registry, reads it through
`evolve.config.plugins`, handed the registry here. Listing the names imports no algorithm, so the
CLI starts at once (no numpy, no dataclasses).
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Iterator, Mapping
from typing import NamedTuple

from evolve.config import plugins

TYPE_CHECKING = False
if TYPE_CHECKING:
    from typing import Any

    from evolve.core.algorithm import Algorithm


class Flag(NamedTuple):
    """An `evolve run` flag that sets one key of its algorithm's section (e.g. `--neat-config`)."""

    name: str
    key: str
    metavar: str
    help: str


class Plot(NamedTuple):
    """An `evolve plot NAME --FLAG` figure of one run of its algorithm (e.g. NEAT's species).

    `target` is `module:function`, a function of the run directory returning a matplotlib Figure.
    """

    flag: str
    target: str
    help: str


class Entry(NamedTuple):
    """Where an algorithm lives, and what the CLI offers for it before importing it."""

    target: str | type[Algorithm]
    flags: tuple[Flag, ...] = ()
    plots: tuple[Plot, ...] = ()
    compare: bool = False  # among `evolve compare`'s default --algos


def load_target(target: str) -> Any:
    """The object a `module:name` string names."""
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


def _checked_name(cls: type) -> str:
    """`cls.name`, if it can name an algorithm: it is its `[NAME]` section and `--algo` value."""
    from evolve.config.sections import COMMON

    name = getattr(cls, "name", None)
    if not (isinstance(name, str) and re.fullmatch(r"[A-Za-z0-9_-]+", name)):
        raise ValueError(
            f"{cls.__name__}.name = {name!r}: must be a TOML bare key (letters, digits, '_' and "
            "'-'), as it names the algorithm's config section and run.algorithm's value"
        )
    if name in COMMON:
        raise ValueError(
            f"{cls.__name__}.name = {name!r}: the config's own [{name}] section has that name; "
            "choose another"
        )
    return name


class Registry(Mapping[str, "type[Algorithm]"]):
    """Algorithm names to classes; a class is imported the first time it is looked up."""

    def __init__(self, entries: dict[str, Entry]) -> None:
        self.entries = dict(entries)

    def __getitem__(self, name: str) -> type[Algorithm]:
        entry = self.entries.get(name)
        if entry is None:
            raise KeyError(name)
        if isinstance(entry.target, str):
            cls = load_target(entry.target)
            entry = self.entries[name] = entry._replace(target=cls)
        return entry.target  # type: ignore[return-value]

    def __iter__(self) -> Iterator[str]:
        return iter(self.entries)

    def __len__(self) -> int:
        return len(self.entries)

    def get_class(self, name: str, origin: str = "run.algorithm") -> type[Algorithm]:
        """The class registered as `name`; `UsageError` naming the known ones otherwise."""
        from evolve.errors import UsageError  # traceback, which it imports, is slow to import

        if name not in self.entries:
            raise UsageError(f"{origin}: unknown algorithm {name!r} (known: {', '.join(self)})")
        return self[name]

    def declare(
        self,
        name: str,
        target: str,
        *,
        flags: tuple[Flag, ...] = (),
        plots: tuple[Plot, ...] = (),
        compare: bool = False,
    ) -> None:
        """Add an algorithm by where it lives (`module:Class`), imported when first looked up."""
        if name in self.entries:
            raise ValueError(f"an algorithm named {name!r} is already registered")
        self.entries[name] = Entry(target, flags, plots, compare)

    def register(
        self,
        cls: type[Algorithm],
        *,
        flags: tuple[Flag, ...] = (),
        plots: tuple[Plot, ...] = (),
        replace: bool = False,
    ) -> type[Algorithm]:
        """Add an algorithm under `cls.name`; returns the class, so it also works as a decorator."""
        from evolve.core.algorithm import Algorithm

        if not (isinstance(cls, type) and issubclass(cls, Algorithm)):
            raise TypeError(f"{cls!r} is not an evolve.Algorithm subclass")
        name = _checked_name(cls)
        if name in self.entries and not replace:
            raise ValueError(f"an algorithm named {name!r} is already registered")
        self.entries[name] = Entry(cls, flags, plots)
        return cls

    def unregister(self, name: str) -> None:
        """Remove an algorithm (one registered at runtime, say, when a test ends)."""
        self.entries.pop(name, None)


ALGORITHMS = Registry({})
register = ALGORITHMS.register
plugins.use(ALGORITHMS)

__all__ = ["ALGORITHMS", "Entry", "Flag", "Plot", "Registry", "register"]
