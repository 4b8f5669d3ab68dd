"""Validating raw values into a `Config`: types, ranges, cross-field checks, unknown keys."""

import dataclasses
from pathlib import Path
from typing import Any

from evolve.config.plugins import algorithms
from evolve.config.sections import COMMON, Config, check_value, show
from evolve.config.sources import Sources, read_toml
from evolve.errors import UsageError


def _problem(origin: str, section: str, key: str, value: Any, message: str) -> UsageError:
    return UsageError(f"{origin}: {section}.{key} = {show(value)}: {message}")


def build_section(name: str, cls: type[Any], sources: Sources) -> Any:
    """One section from the sources' values for it; `UsageError` on the first bad one."""
    values = {}
    for (section, key), raw in sources.values.items():
        if section != name:
            continue
        try:
            values[key] = check_value(cls, section, key, raw)
        except ValueError as exc:
            raise _problem(sources.origin(section, key), section, key, raw, str(exc)) from None
    built = cls(**values)
    for key, message in getattr(built, "check", lambda: [])():
        set_keys = [k for (section, k) in sources.origins if section == name]
        involved = key if key in set_keys else next((k for k in set_keys if k in message), None)
        origin = sources.origin(name, involved, "defaults") if involved else "defaults"
        raise _problem(origin, name, key, getattr(built, key), message)
    return built


def build(sources: Sources) -> Config:
    """Validate raw values into a `Config`; raises `UsageError` on the first bad value.

    The selected algorithm's defaults for other sections (`Algorithm.config_defaults`) sit below
    every source. Besides the common sections, the config holds the selected algorithm's section
    and every other algorithm section a source set (each validated).
    """
    registered = algorithms()
    known = [*COMMON, *registered]
    for section, key in sources.values:
        if section not in known:
            raise UsageError(
                f"{sources.origin(section, key)}: unknown section [{section}] "
                f"(known: {', '.join(known)})"
            )
    run = build_section("run", COMMON["run"], sources)
    cls = registered[run.algorithm]
    sources = sources.copy()
    for section, values in cls.config_defaults.items():
        for key, value in values.items():
            if (section, key) not in sources.values:
                sources.set(section, key, value, f"{run.algorithm} defaults")
    common = {name: build_section(name, section, sources) for name, section in COMMON.items()}
    chosen = {run.algorithm} | {s for s, _ in sources.values if s in registered}
    own = {name: build_section(name, registered[name].Settings, sources) for name in chosen}
    return Config(**common, algorithms=dict(sorted(own.items())))


def sections() -> dict[str, type[Any]]:
    """Every section a config can have: the common ones, then each registered algorithm's."""
    return {**COMMON, **{name: cls.Settings for name, cls in algorithms().items()}}


def load_file(path: Path) -> Config:
    """A config from a TOML file alone (a run's `config.toml`)."""
    sources = Sources()
    sources.add_table(read_toml(path), str(path))
    return build(sources)


def selected_only_problems(config: Config, sources: Sources | None) -> None:
    """`UsageError` for a `selected_only` key set in the section of an algorithm not selected."""
    for name, section in config.algorithms.items():
        if name == config.run.algorithm:
            continue
        for f in dataclasses.fields(section):
            value = getattr(section, f.name)
            if f.metadata.get("selected_only") and value != f.default:
                origin = sources.origin(name, f.name) if sources else "config"
                raise _problem(origin, name, f.name, value, f"only used with --algo {name}")
