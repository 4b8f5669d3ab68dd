"""`Config`, and validating raw values into one: types, ranges, cross-field checks, unknown keys.

A `Config` holds the common sections (`sections`) and the algorithms' own (`plugins`).
"""

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evolve.config.plugins import algorithms
from evolve.config.sections import (
    COMMON,
    EnvSection,
    EvaluationSection,
    PolicySection,
    RunSection,
    check_value,
    playable_starts,
    show,
)
from evolve.config.sources import Sources, read_toml
from evolve.errors import UsageError


@dataclass(frozen=True)
class Config:
    """A validated configuration: the common sections and the algorithms' sections.

    `algorithms` holds the selected algorithm's section and any other one a source set.
    """

    run: RunSection
    env: EnvSection
    policy: PolicySection
    evaluation: EvaluationSection
    algorithms: Mapping[str, Any]

    @property
    def algorithm(self) -> Any:
        """The settings of the selected algorithm."""
        return self.algorithms[self.run.algorithm]

    def section(self, name: str) -> Any:
        """A section by name: a common one, or an algorithm's (its defaults if none was set)."""
        if name in COMMON:
            return getattr(self, name)
        if name in self.algorithms:
            return self.algorithms[name]
        registered = algorithms()
        if name not in registered:
            known = ", ".join([*COMMON, *registered])
            raise UsageError(f"unknown section [{name}] (known: {known})")
        return registered[name].Settings()

    def replace(self, section: str, **values: Any) -> "Config":
        """A copy with some values of one section changed, each validated like a source's.

        >>> Config.defaults().replace("ga", sigma=0.05).algorithm.sigma
        0.05
        >>> Config.defaults().replace("ga", sigma=-5.0)
        Traceback (most recent call last):
        ...
        evolve.errors.UsageError: replace: ga.sigma = -5.0: must be >= 0.0
        """
        current = self.section(section)
        cls = type(current)
        converted = {}
        for key, value in values.items():
            try:
                converted[key] = check_value(cls, section, key, value)
            except ValueError as exc:
                raise UsageError(f"replace: {section}.{key} = {show(value)}: {exc}") from None
        new = dataclasses.replace(current, **converted)
        for key, message in getattr(new, "check", lambda: [])():
            raise UsageError(f"replace: {section}.{key} = {show(getattr(new, key))}: {message}")
        if section in COMMON:
            config = dataclasses.replace(self, **{section: new})
            if section == "run" and new.algorithm not in self.algorithms:
                algorithms = {**self.algorithms, new.algorithm: config.section(new.algorithm)}
                config = dataclasses.replace(config, algorithms=algorithms)
            return config
        return dataclasses.replace(self, algorithms={**self.algorithms, section: new})

    @classmethod
    def defaults(cls) -> "Config":
        """Every default value (the GA on CartPole-v1), not resolved for an env."""
        return build(Sources())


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


def _check_overrides(sources: Sources, registered: Mapping[str, Any]) -> None:
    """`UsageError` for an override table of no algorithm, or a bad key or value in one."""
    for algorithm, table in sources.overrides.items():
        for (section, key), (value, origin) in table.items():
            where = f"{algorithm}.{section}.{key}"
            if algorithm not in registered:
                known = ", ".join(registered)
                raise UsageError(
                    f"{origin}: [{algorithm}.{section}]: overrides for no algorithm (known: {known})"
                )
            if (section, key) == ("run", "algorithm"):
                raise UsageError(f"{origin}: {where}: an override cannot choose the algorithm")
            try:
                check_value(COMMON[section], section, key, value)
            except ValueError as exc:
                raise UsageError(f"{origin}: {where} = {show(value)}: {exc}") from None


def build(sources: Sources) -> Config:
    """Validate raw values into a `Config`; raises `UsageError` on the first bad value.

    The selected algorithm's override tables (`[ppo.policy]`: `Sources.for_algorithm`) replace
    what their file set in those sections; its defaults for other sections
    (`Algorithm.config_defaults`, and its `Algorithm.starts` for `evaluation.starts`) sit below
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
    _check_overrides(sources, registered)
    run = build_section("run", COMMON["run"], sources)
    cls = registered[run.algorithm]
    sources = sources.for_algorithm(run.algorithm)
    defaults = {("evaluation", "starts"): cls.starts}
    for section, values in cls.config_defaults.items():
        defaults.update({(section, key): value for key, value in values.items()})
    for (section, key), value in defaults.items():
        if (section, key) not in sources.values:
            sources.set(section, key, value, f"{run.algorithm} defaults")
    common = {name: build_section(name, section, sources) for name, section in COMMON.items()}
    chosen = {run.algorithm} | {s for s, _ in sources.values if s in registered}
    own = {name: build_section(name, registered[name].Settings, sources) for name in chosen}
    return Config(**common, algorithms=dict(sorted(own.items())))


def sections() -> dict[str, type[Any]]:
    """Every section a config can have: the common ones, then each registered algorithm's."""
    return {**COMMON, **{name: cls.Settings for name, cls in algorithms().items()}}


def saved_sources(path: Path) -> Sources:
    """A run's `config.toml` as sources; a key a section of it lacks means the key's `before`.

    A run's `config.toml` writes every key out, so a key it lacks was added after the run was
    made; where that key declares the value that repeats what runs did before it (`setting`'s
    `before`, e.g. `cma-es.active = false`), the run gets that value, not the new default, and
    resumes exactly as it would have before.
    """
    table = read_toml(path)
    sources = Sources()
    sources.add_table(table, str(path))
    known = sections()
    for name, body in table.items():
        for f in dataclasses.fields(known[name]) if name in known else ():
            before = f.metadata.get("before")
            if before is not None and f.name not in body:
                sources.set(name, f.name, before, f"{path} (made before {name}.{f.name} existed)")
    return sources


def load_file(path: Path) -> Config:
    """A config from a TOML file alone (a run's `config.toml`: see `saved_sources`)."""
    return build(saved_sources(path))


def starts_problems(config: Config, sources: Sources | None) -> None:
    """`UsageError` for `evaluation.starts = "pairs"` with an algorithm that has no pairs."""
    starts, name = config.evaluation.starts, config.run.algorithm
    if starts not in playable_starts(algorithms()[name]):
        origin = sources.origin("evaluation", "starts") if sources else "config"
        message = f"--algo {name} has no mirrored pairs (use shared or own)"
        raise _problem(origin, "evaluation", "starts", starts, message)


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
