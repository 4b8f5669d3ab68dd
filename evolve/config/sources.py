"""Where config values come from: presets, TOML files, flags and `section.key=value` overrides.

Every value remembers where it came from, so a bad one is reported as one line naming the file or
flag, the key and the value.
"""

import os
import tomllib
from pathlib import Path
from typing import Any

from evolve import safe_files
from evolve.config.presets import DEFAULT, preset_names, preset_path
from evolve.errors import UsageError

MAX_BYTES = 1 << 20
"""The largest TOML file read (1 MiB; a resolved config is about 1 KiB)."""
COMMON_NAMES = ("run", "env", "policy", "evaluation")
"""The common sections, which an algorithm's section may override for its own runs."""


class Sources:
    """Raw values by (section, key), each with the place it came from.

    `overrides` holds a file's per-algorithm tables: `[ppo.policy]` in a preset is what the
    preset's `[policy]` becomes when ppo is the algorithm run, by algorithm, then (section, key),
    with the value and the file it came from (`for_algorithm` applies them).
    """

    def __init__(self) -> None:
        self.values: dict[tuple[str, str], Any] = {}
        self.origins: dict[tuple[str, str], str] = {}
        self.overrides: dict[str, dict[tuple[str, str], tuple[Any, str]]] = {}

    def set(self, section: str, key: str, value: Any, origin: str) -> None:
        """Set one value (a later set wins)."""
        self.values[(section, key)] = value
        self.origins[(section, key)] = origin

    def origin(self, section: str, key: str, default: str = "config") -> str:
        """Where a value came from (`default` if no source set it)."""
        return self.origins.get((section, key), default)

    def copy(self) -> "Sources":
        """An independent copy."""
        other = Sources()
        other.values, other.origins = dict(self.values), dict(self.origins)
        other.overrides = {name: dict(table) for name, table in self.overrides.items()}
        return other

    def add_table(self, table: dict[str, Any], origin: str) -> None:
        """Add a parsed TOML document: sections of keys, and algorithms' override tables."""
        for section, body in table.items():
            if not isinstance(body, dict):
                raise UsageError(f"{origin}: {section} = {body!r}: expected a [section] of keys")
            for key, value in body.items():
                if section not in COMMON_NAMES and key in COMMON_NAMES and isinstance(value, dict):
                    own = self.overrides.setdefault(section, {})
                    for name, item in value.items():
                        own[(key, name)] = (item, origin)
                else:
                    self.set(section, key, value, origin)

    def for_algorithm(self, algorithm: str) -> "Sources":
        """A copy with `algorithm`'s override tables applied.

        An override replaces what its own file set in the common section, or its default; a
        value from anywhere else (a flag, `--set`, an override of the API) stays.
        """
        other = self.copy()
        for (section, key), (value, origin) in self.overrides.get(algorithm, {}).items():
            if self.origins.get((section, key), origin) == origin:
                other.set(section, key, value, f"{origin} [{algorithm}.{section}]")
        return other

    def apply(self, text: str) -> None:
        """Apply one `section.key=value` (`--set`); nested keys merge into the table there."""
        section, key, value = parse_assignment(text)
        current = self.values.get((section, key))
        if isinstance(value, dict) and isinstance(current, dict):
            value = {**current, **value}
        self.set(section, key, value, f"--set {text}")


def read_toml(path: Path, label: str | None = None, named: bool = False) -> dict[str, Any]:
    """Parse a TOML file of at most `MAX_BYTES`, with errors naming the file.

    Without `named` (a run directory's `config.toml`) it must be a regular file, not a symlink;
    a file the user `named` may be a symlink or a pipe (`evolve run <(...)`).
    """
    label = label or str(path)
    try:
        text = safe_files.read_bytes(path, MAX_BYTES, named).decode()
        return tomllib.loads(text)
    except safe_files.UnsafeFile as exc:
        raise UsageError(f"{label}: {'no such file' if exc.missing else exc.problem}") from exc
    except UnicodeDecodeError as exc:
        raise UsageError(f"{label}: cannot read: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{label}: invalid TOML: {exc}") from exc


def load_source(source: str | os.PathLike[str] | None) -> Sources:
    """Sources from a preset name or a TOML file path (None: the default preset, cartpole)."""
    sources = Sources()
    source = os.fspath(source) if source is not None else DEFAULT
    if source.endswith(".toml") or os.sep in source or Path(source).is_file():
        sources.add_table(read_toml(Path(source), named=True), source)
        return sources
    if source not in preset_names():
        raise UsageError(
            f"{source!r} is neither a config file nor a preset (presets: {', '.join(preset_names())})"
        )
    preset = Path(preset_path(source))
    sources.add_table(read_toml(preset, f"preset {source}", named=True), f"preset {source}")
    return sources


def parse_assignment(text: str) -> tuple[str, str, Any]:
    """`section.key=value` -> (section, key, value); the value is read as TOML, else as a string.

    >>> parse_assignment("ga.sigma=0.05")
    ('ga', 'sigma', 0.05)
    >>> parse_assignment("env.id=Acrobot-v1")
    ('env', 'id', 'Acrobot-v1')
    >>> parse_assignment("env.kwargs.gravity=5")
    ('env', 'kwargs', {'gravity': 5})
    """
    name, sep, raw = text.partition("=")
    parts = name.strip().split(".")
    if not sep or len(parts) < 2 or not all(parts):
        raise UsageError(f"--set {text!r}: expected SECTION.KEY=VALUE")
    try:
        value: Any = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    for key in reversed(parts[2:]):
        value = {key: value}
    return parts[0], parts[1], value
