"""Configuration: typed sections, presets and TOML files, overrides, validation, resolution.

A config is built from one source (a preset name or a TOML file) plus overrides (CLI flags,
`--set section.key=value`, or a mapping in Python). Every value remembers where it came from
(`sources`), so a bad one is reported as one line naming the file or flag, the key and the value
(`validation`, with each key declared once in `fields` and `sections`). `resolve` then fills in
what depends on the env and the machine (`resolution`), and `dumps` writes every value out
(`toml`). The names below are imported on first use, so that the CLI's parser can list the
presets (`presets`) at once.
"""

import importlib

TYPE_CHECKING = False
if TYPE_CHECKING:
    from evolve.config.presets import preset_names
    from evolve.config.resolution import resolve
    from evolve.config.sources import Sources, load_source, parse_assignment, read_toml
    from evolve.config.toml import dumps
    from evolve.config.validation import Config, build, load_file, saved_sources

_EXPORTS = {
    "Config": "validation",
    "Sources": "sources",
    "build": "validation",
    "dumps": "toml",
    "load_file": "validation",
    "load_source": "sources",
    "parse_assignment": "sources",
    "preset_names": "presets",
    "read_toml": "sources",
    "resolve": "resolution",
    "saved_sources": "validation",
}


def __getattr__(name: str) -> object:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'evolve.config' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"evolve.config.{module}"), name)
    globals()[name] = value
    return value


__all__ = [
    "Config",
    "Sources",
    "build",
    "dumps",
    "load_file",
    "load_source",
    "parse_assignment",
    "preset_names",
    "read_toml",
    "resolve",
    "saved_sources",
]
