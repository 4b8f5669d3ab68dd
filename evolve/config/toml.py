"""Writing a config back as TOML: every value, for the run directory's `config.toml`."""

import dataclasses
import math
from typing import Any

from evolve.config.sections import COMMON
from evolve.config.validation import Config


def toml_value(value: Any) -> str:
    """One value as TOML (floats exactly, with inf spelled as TOML spells it)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def dumps(config: Config) -> str:
    """Every value of the config as TOML (the selected algorithm's section only)."""
    lines = []
    chosen = config.run.algorithm
    sections = [(n, getattr(config, n)) for n in COMMON]
    for name, section in [*sections, (chosen, config.algorithm)]:
        lines.append(f"[{name}]")
        tables = []
        for f in dataclasses.fields(section):
            value = getattr(section, f.name)
            if isinstance(value, dict):
                tables.append((f.name, value))
            elif value is not None:
                lines.append(f"{f.name} = {toml_value(value)}")
        for key, table in tables:
            lines.append(f"\n[{name}.{key}]")
            lines.extend(f"{k} = {toml_value(v)}" for k, v in table.items())
        lines.append("")
    return "\n".join(lines)
