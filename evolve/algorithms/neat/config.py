"""neat-python configs, from our `[neat]` section or from a standard neat-python INI file.

Either way the values are checked here, then written as INI text to a temp file that neat-python
itself parses (`neat.Config` with DefaultGenome, DefaultReproduction, DefaultSpeciesSet and
DefaultStagnation). A bad key or value is one `UsageError` line naming the file (or `[neat]`'s
origin), the key and the value. Checked beyond what neat-python checks: unknown keys in every
section, probabilities and rates (`*_prob`, `*_rate*`) in [0, 1], sizes >= 1, standard deviations,
powers and counts >= 0, min <= max, activation and aggregation names the network compiler knows,
and `feed_forward = True` (recurrent genomes are not supported).

Termination is evolve's to decide (`[run]` target, generations, max_env_steps), so every config
built here has `no_fitness_termination = True`; our section has no fitness_criterion,
fitness_threshold or no_fitness_termination keys, and a file's are parsed but have no effect.
NEAT is seeded from the run seed: neat-python's own `seed` key is refused. `num_inputs` and
`num_outputs` come from the env.

A file that leaves out a key neat-python has a default for gets neat-python's documented default,
written out explicitly. (One difference: neat-python 2.0 passes the default of
`single_structural_mutation` on as the string 'false', which Python treats as true; here it is
False, as documented.)
"""

import configparser
import difflib
import math
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import neat
from neat.math_util import stat_functions

from evolve.algorithms.neat.functions import ACTIVATION_NAMES, AGGREGATION_NAMES
from evolve.errors import UsageError

RECURRENT_MESSAGE = (
    "recurrent NEAT genomes (feed_forward = False) are not supported: set "
    "feed_forward = True in the genome section; only neat.nn.FeedForwardNetwork "
    "networks are compiled"
)
"""The refusal of `feed_forward = False`, word for word that of `compile_genome`."""

_SECTIONS: dict[str, dict[str, Any]] = {
    "NEAT": {
        "pop_size": 100,
        "reset_on_extinction": False,
    },
    "DefaultGenome": {
        "num_hidden": 0,
        "feed_forward": True,
        "initial_connection": "full_direct",
        "compatibility_disjoint_coefficient": 1.0,
        "compatibility_weight_coefficient": 0.5,
        "conn_add_prob": 0.5,
        "conn_delete_prob": 0.3,
        "node_add_prob": 0.2,
        "node_delete_prob": 0.1,
        "single_structural_mutation": False,
        "structural_mutation_surer": "default",
        "activation_default": "tanh",
        "activation_options": ["tanh"],
        "activation_mutate_rate": 0.0,
        "aggregation_default": "sum",
        "aggregation_options": ["sum"],
        "aggregation_mutate_rate": 0.0,
        "bias_init_mean": 0.0,
        "bias_init_stdev": 1.0,
        "bias_init_type": "gaussian",
        "bias_replace_rate": 0.1,
        "bias_mutate_rate": 0.7,
        "bias_mutate_power": 0.5,
        "bias_max_value": 30.0,
        "bias_min_value": -30.0,
        "response_init_mean": 1.0,
        "response_init_stdev": 0.0,
        "response_init_type": "gaussian",
        "response_replace_rate": 0.0,
        "response_mutate_rate": 0.0,
        "response_mutate_power": 0.0,
        "response_max_value": 30.0,
        "response_min_value": -30.0,
        "time_constant_init_mean": 1.0,
        "time_constant_init_stdev": 0.0,
        "time_constant_init_type": "gaussian",
        "time_constant_replace_rate": 0.0,
        "time_constant_mutate_rate": 0.0,
        "time_constant_mutate_power": 0.0,
        "time_constant_max_value": 10.0,
        "time_constant_min_value": 0.01,
        "weight_init_mean": 0.0,
        "weight_init_stdev": 1.0,
        "weight_init_type": "gaussian",
        "weight_replace_rate": 0.1,
        "weight_mutate_rate": 0.8,
        "weight_mutate_power": 0.5,
        "weight_max_value": 30.0,
        "weight_min_value": -30.0,
        "enabled_default": True,
        "enabled_mutate_rate": 0.01,
        "enabled_rate_to_true_add": 0.0,
        "enabled_rate_to_false_add": 0.0,
    },
    "DefaultSpeciesSet": {
        "compatibility_threshold": 3.0,
    },
    "DefaultStagnation": {
        "species_fitness_func": "max",
        "max_stagnation": 20,
        "species_elitism": 2,
    },
    "DefaultReproduction": {
        "elitism": 2,
        "survival_threshold": 0.2,
        "min_species_size": 2,
    },
}

NEAT_DEFAULTS: dict[str, Any] = {k: v for body in _SECTIONS.values() for k, v in body.items()}
"""Our `[neat]` section: neat-python's key names, with defaults for a CartPole-style task."""

SECTION_OF = {key: name for name, body in _SECTIONS.items() for key in body}
"""The section of neat-python's config file each key belongs in (`DefaultGenome`, ...)."""

# What neat-python uses when a file leaves a key out (the other keys it requires).
_NEAT_FILE_DEFAULTS: dict[str, Any] = {
    "single_structural_mutation": False,
    "structural_mutation_surer": "default",
    "initial_connection": "unconnected",
    **{f"{a}_init_type": "gaussian" for a in ("bias", "response", "weight")},
    **{
        f"time_constant_{k}": NEAT_DEFAULTS[f"time_constant_{k}"]
        for k in (
            "init_mean init_stdev init_type replace_rate mutate_rate mutate_power max_value "
            "min_value".split()
        )
    },
    "activation_default": "random",
    "aggregation_default": "random",
    "enabled_rate_to_true_add": 0.0,
    "enabled_rate_to_false_add": 0.0,
    "species_fitness_func": "mean",
    "max_stagnation": 15,
    "species_elitism": 0,
    "elitism": 0,
    "survival_threshold": 0.2,
    "min_species_size": 1,
}

_TERMINATION = "evolve decides when a run ends: use [run] target, generations or max_env_steps"

# Keys neat-python reads that our section leaves out: their section, a value of their type, and
# why `[neat]` refuses them.
_OTHER_KEYS: dict[str, tuple[str, Any, str]] = {
    "num_inputs": ("DefaultGenome", 0, "set from the env's observation space"),
    "num_outputs": ("DefaultGenome", 0, "set from the env's action space"),
    "fitness_criterion": ("NEAT", "max", _TERMINATION),
    "fitness_threshold": ("NEAT", 0.0, _TERMINATION),
    "no_fitness_termination": ("NEAT", False, _TERMINATION),
    "seed": ("NEAT", 0, "NEAT is seeded from the run seed: use [run] seed (--seed)"),
}

# Kinds beyond those of the default's type: a bool or one word.
_WORD_OR_BOOL = {"enabled_default": ("random", "none"), "structural_mutation_surer": ("default",)}
_TRUE = ("1", "yes", "true", "on")
_FALSE = ("0", "no", "false", "off")


def _word_or_bool(key: str) -> str:
    *words, last = ("true", "false", *_WORD_OR_BOOL[key])
    return f"must be {', '.join(words)} or {last}"


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _coerce(key: str, value: Any) -> tuple[Any, str | None]:
    """A `[neat]` value (from TOML) as its key's type, or an error message."""
    default = NEAT_DEFAULTS[key]
    if key in _WORD_OR_BOOL:
        words = _WORD_OR_BOOL[key]
        if isinstance(value, bool) or value in words:
            return value, None
        return value, _word_or_bool(key)
    if isinstance(default, bool):
        return value, None if isinstance(value, bool) else "must be true or false"
    if isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
        return value, None if ok else "must be an integer"
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return value, "must be a number"
        return float(value), None
    if isinstance(default, list):
        if isinstance(value, str):
            value = value.split()
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            return value, "must be a list of names"
        return list(value), None
    return value, None if isinstance(value, str) else "must be a string"


def _parse_ini(key: str, text: str) -> tuple[Any, str | None]:
    """An INI value as its key's type, or an error message."""
    word = text.strip().lower()
    default = NEAT_DEFAULTS[key] if key in NEAT_DEFAULTS else _OTHER_KEYS[key][1]
    if key in _WORD_OR_BOOL:
        if word in _WORD_OR_BOOL[key]:
            return word, None
        if word in _TRUE or word in _FALSE:
            return word in _TRUE, None
        return text, _word_or_bool(key)
    if isinstance(default, bool):
        if word in _TRUE or word in _FALSE:
            return word in _TRUE, None
        return text, "must be true or false"
    try:
        if isinstance(default, int):
            return int(text), None
        if isinstance(default, float):
            return float(text), None
    except ValueError:
        return text, "must be an integer" if isinstance(default, int) else "must be a number"
    if isinstance(default, list):
        return text.split(), None
    return text.strip(), None


def _check_value(key: str, value: Any) -> str | None:
    """What is wrong with one typed value (None: nothing)."""
    if isinstance(value, float):
        if math.isnan(value):
            return "must be a number, not NaN"
        if math.isinf(value) and not key.endswith(("_max_value", "_min_value")):
            return "must be finite"
    texts = value if isinstance(value, list) else [value]
    if any(isinstance(t, str) and not t.isprintable() for t in texts):
        return "must be one line of printable text"
    if key == "feed_forward" and value is not True:
        return RECURRENT_MESSAGE
    if key.endswith("_prob") or "_rate" in key:
        return None if 0.0 <= value <= 1.0 else "must be between 0 and 1"
    if key == "survival_threshold":
        return None if 0.0 < value <= 1.0 else "must be > 0 and <= 1"
    if key in ("pop_size", "min_species_size", "max_stagnation"):
        return None if value >= 1 else "must be >= 1"
    if key.endswith(("_stdev", "_power", "_coefficient")) or key in (
        "num_hidden",
        "elitism",
        "species_elitism",
    ):
        return None if value >= 0 else "must be >= 0"
    if key == "compatibility_threshold":
        return None if value > 0 else "must be > 0"
    if key.endswith("_init_type") and not any(
        w in value.lower() for w in ("gauss", "normal", "uniform")
    ):
        return "must be gaussian or uniform"
    if key == "species_fitness_func" and value not in stat_functions:
        return f"must be one of {', '.join(stat_functions)}"
    if key == "initial_connection":
        return _check_initial_connection(value)
    for kind, names in (("activation", ACTIVATION_NAMES), ("aggregation", AGGREGATION_NAMES)):
        if key == f"{kind}_options":
            unknown = [v for v in value if v not in names]
            if not value or unknown:
                return (
                    f"must be names of neat-python's built-in {kind} functions: {', '.join(names)}"
                )
    return None


def _check_initial_connection(value: str) -> str | None:
    words = value.split()
    allowed = neat.genome.DefaultGenomeConfig.allowed_connectivity
    if not words or words[0] not in allowed:
        return f"must be one of {', '.join(allowed)}"
    if words[0].startswith("partial"):
        try:
            fraction = float(words[1]) if len(words) == 2 else math.nan
        except ValueError:
            fraction = math.nan
        if not 0.0 <= fraction <= 1.0:
            return f"must be '{words[0]} FRACTION' with a fraction between 0 and 1"
    elif len(words) != 1:
        return f"takes no fraction after {words[0]}"
    return None


def _check(values: Mapping[str, Any]) -> tuple[str, str] | None:
    """The first bad (key, message) of a complete set of typed values."""
    for key, value in values.items():
        message = _check_value(key, value)
        if message:
            return key, message
    for attribute in ("bias", "response", "time_constant", "weight"):
        low, high = values[f"{attribute}_min_value"], values[f"{attribute}_max_value"]
        if low > high:
            return f"{attribute}_min_value", f"must be <= {attribute}_max_value ({high})"
    for kind in ("activation", "aggregation"):
        default, options = values[f"{kind}_default"], values[f"{kind}_options"]
        if default not in ("random", "none", *options):
            return (
                f"{kind}_default",
                f"must be random or one of {kind}_options ({' '.join(options)})",
            )
    return None


def _ini_value(value: Any) -> str:
    if isinstance(value, bool):
        return "True" if value else "False"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list):
        return " ".join(value)
    return str(value)


def load(path: Path | str) -> Any:
    """neat-python's own parse of an INI file: `neat.Config` with its four default classes."""
    return neat.Config(
        neat.DefaultGenome,
        neat.DefaultReproduction,
        neat.DefaultSpeciesSet,
        neat.DefaultStagnation,
        str(path),
    )


def loads(text: str) -> Any:
    """`load` of INI text, through a temporary file (neat-python reads only files)."""
    with tempfile.TemporaryDirectory(prefix="evolve-neat-") as folder:
        path = Path(folder) / "neat.ini"
        path.write_text(text)
        return load(path)


def _parse(
    values: Mapping[str, Any],
    num_inputs: int,
    num_outputs: int,
    neat_extra: Mapping[str, Any],
    origin: str,
) -> Any:
    """A `neat.Config` parsed by neat-python from INI text written from checked values."""
    extra = {
        "NEAT": {
            "fitness_criterion": "max",
            "fitness_threshold": math.inf,
            **neat_extra,
            "no_fitness_termination": True,
        },
        "DefaultGenome": {"num_inputs": num_inputs, "num_outputs": num_outputs},
    }
    lines = []
    for section, body in _SECTIONS.items():
        items = {**extra.get(section, {}), **{key: values[key] for key in body}}
        lines.append(f"[{section}]")
        lines.extend(f"{key} = {_ini_value(value)}" for key, value in items.items())
        lines.append("")
    try:
        return loads("\n".join(lines))
    except Exception as exc:  # neat-python raises Exception, RuntimeError, NameError, ...
        message = " ".join(str(exc).split())
        raise UsageError(f"{origin}: neat-python rejects the config: {message}") from exc


def config_from_section(
    values: Mapping[str, Any],
    num_inputs: int,
    num_outputs: int,
    origin: str | Mapping[str, str] = "[neat]",
) -> Any:
    """A `neat.Config` from our `[neat]` section (neat-python's key names, TOML-typed values).

    Args:
        values: some keys of `NEAT_DEFAULTS`; the others take their defaults.
        num_inputs: the env's observation size.
        num_outputs: the network outputs the env's action head needs.
        origin: where the values come from (a file, a flag), for error messages; or a
            mapping key -> origin ("defaults" for keys it lacks).

    Returns:
        The parsed config, with `no_fitness_termination = True`.

    Raises:
        UsageError: `ORIGIN: neat.KEY = VALUE: problem` for the first bad key or value.

    """

    def problem(key: str, value: Any, message: str) -> UsageError:
        where = origin if isinstance(origin, str) else origin.get(key, "defaults")
        return UsageError(f"{where}: neat.{key} = {_show(value)}: {message}")

    resolved = dict(NEAT_DEFAULTS)
    for key, raw in values.items():
        if key in _OTHER_KEYS:
            raise problem(key, raw, f"not a [neat] key: {_OTHER_KEYS[key][2]}")
        if key not in NEAT_DEFAULTS:
            close = difflib.get_close_matches(key, NEAT_DEFAULTS, n=1)
            raise problem(
                key, raw, "unknown key" + (f" (did you mean {close[0]}?)" if close else "")
            )
        value, message = _coerce(key, raw)
        if message:
            raise problem(key, raw, message)
        resolved[key] = value
    bad = _check(resolved)
    if bad:
        key, message = bad
        raise problem(key, values.get(key, resolved[key]), message)
    label = origin if isinstance(origin, str) else "[neat]"
    return _parse(resolved, num_inputs, num_outputs, {}, label)


def _read_ini(path: Path) -> configparser.ConfigParser:
    parser = configparser.ConfigParser(interpolation=None)
    try:
        with open(path) as f:
            parser.read_file(f)
    except FileNotFoundError as exc:
        raise UsageError(f"{path}: no such file") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path}: cannot read: {exc}") from exc
    except configparser.Error as exc:
        message = " ".join(str(exc).split())
        raise UsageError(f"{path}: not a neat-python config (INI) file: {message}") from exc
    if parser.defaults():
        raise UsageError(f"{path}: [DEFAULT] is not supported: put each key in its own section")
    for section in parser.sections():
        if section not in _SECTIONS:
            raise UsageError(f"{path}: unknown section [{section}] (known: {', '.join(_SECTIONS)})")
    for section in _SECTIONS:
        if not parser.has_section(section):
            raise UsageError(f"{path}: missing section [{section}]")
    return parser


def _home(key: str) -> str | None:
    """The section a key belongs in (None: not a key neat-python reads)."""
    return SECTION_OF.get(key) or _OTHER_KEYS.get(key, (None,))[0]


def config_from_file(
    path: str | Path,
    num_inputs: int,
    allowed_outputs: tuple[int, ...],
    env: str = "the env",
) -> Any:
    """A `neat.Config` from a standard neat-python INI file (`--neat-config FILE`).

    `num_inputs` and `num_outputs` may be left out: the env's are used (`allowed_outputs[0]`
    outputs). If given, they must fit the env.

    Args:
        path: the INI file.
        num_inputs: the env's observation size.
        allowed_outputs: the output counts the env's action head accepts, preferred first.
        env: the env's id, for error messages.

    Returns:
        The parsed config, with `no_fitness_termination = True`.

    Raises:
        UsageError: `FILE: [SECTION] KEY = VALUE: problem` for the first bad key or value;
            `FILE: problem` for a missing or unreadable file, a missing section or key.

    """
    path = Path(path)
    parser = _read_ini(path)
    raw = {key: (section, text) for section in _SECTIONS for key, text in parser.items(section)}
    parsed: dict[str, Any] = {}

    def problem(key: str, message: str) -> UsageError:
        section, text = raw.get(key, (_home(key), None))
        shown = _ini_value(parsed[key]) if text is None else text
        return UsageError(f"{path}: [{section}] {key} = {shown}: {message}")

    for key, (section, text) in raw.items():
        home = _home(key)
        if home != section:
            close = difflib.get_close_matches(key, [*NEAT_DEFAULTS, *_OTHER_KEYS], n=1)
            hint = f" (it belongs in [{home}])" if home else ""
            hint = hint or (f" (did you mean {close[0]}?)" if close else "")
            raise problem(key, f"unknown key in [{section}]{hint}")
        if key == "seed":
            raise problem(key, _OTHER_KEYS[key][2])
        value, message = _parse_ini(key, text)
        if message:
            raise problem(key, message)
        parsed[key] = value

    inputs, outputs = parsed.get("num_inputs", num_inputs), parsed.get("num_outputs")
    if inputs != num_inputs:
        raise problem("num_inputs", f"the env {env} has {num_inputs} observation values")
    if outputs is not None and outputs not in allowed_outputs:
        needs = " or ".join(map(str, allowed_outputs))
        raise problem("num_outputs", f"the env {env} needs {needs}")

    resolved = {}
    for key in NEAT_DEFAULTS:
        if key in parsed:
            resolved[key] = parsed[key]
        elif key in _NEAT_FILE_DEFAULTS:
            resolved[key] = parsed[key] = _NEAT_FILE_DEFAULTS[key]
        else:
            raise UsageError(f"{path}: [{SECTION_OF[key]}] {key} is missing (neat-python needs it)")
    bad = _check(resolved)
    if bad:
        raise problem(*bad)
    kept = ("fitness_criterion", "fitness_threshold")  # parsed, but without effect
    neat_extra: dict[str, Any] = {k: parsed[k] for k in kept if k in parsed}
    output_count = allowed_outputs[0] if outputs is None else outputs
    return _parse(resolved, num_inputs, output_count, neat_extra, str(path))


def section_values(config: Any) -> dict[str, Any]:
    """The resolved values of a `neat.Config` as our `[neat]` section (keys of `NEAT_DEFAULTS`).

    `config_from_section(section_values(config), ...)` gives back an equal config.
    """
    owners = {
        "NEAT": config,
        "DefaultGenome": config.genome_config,
        "DefaultSpeciesSet": config.species_set_config,
        "DefaultStagnation": config.stagnation_config,
        "DefaultReproduction": config.reproduction_config,
    }
    values = {}
    for key, section in SECTION_OF.items():
        value = getattr(owners[section], key)
        if key == "initial_connection" and config.genome_config.connection_fraction is not None:
            value = f"{value} {config.genome_config.connection_fraction!r}"
        elif isinstance(value, str) and (
            key in _WORD_OR_BOOL or isinstance(NEAT_DEFAULTS[key], bool)
        ):
            value, _ = _parse_ini(key, value)  # neat-python keeps some booleans as strings
        values[key] = list(value) if isinstance(value, list) else value
    return values
