"""The policy file: one `.npz` that acts as a run's champion does, with numpy alone.

`evolve export NAME --out policy.npz` writes it; `load_policy(path)` reads it back as a callable
on observations (one, or a batch `(n, obs_dim)`), importing neither gymnasium nor neat-python nor
the rest of evolve:

>>> import evolve
>>> policy = evolve.load_policy("policy.npz")       # doctest: +SKIP
>>> action = policy(observation)                    # doctest: +SKIP
>>> actions = policy(observations)                  # doctest: +SKIP

The file is a plain uncompressed npz archive, read with `numpy.load(path, allow_pickle=False)`.
Its member `meta` holds UTF-8 JSON as uint8 bytes:

- `format` ("evolve-policy"), `format_version` (`FORMAT_VERSION`), `evolve_version`;
- `env`, `env_kwargs` and `max_episode_steps`: the env it was evolved on, as the run made it;
- `observation`: `dim` and `dtype` (float32 or float64: what observations are cast to first);
- `filter`: null, or `{"clip": C}` with arrays `obs_mean` and `obs_std` (the normalisation
  the champion was evaluated with: `clip((obs - mean) / std, -C, C)`, C = 0 for no clip);
- `network`: `{"kind": "mlp", "sizes": [obs_dim, hidden..., n_outputs], "activation": A}` with
  float32 (or float64, all alike) arrays `weight_K` `(in, out)` and `bias_K` `(out,)` per layer K
  (a linear policy has one layer), or `{"kind": "neat", "n_inputs": N, "activations": [...], "aggregations":
  [...]}` with a compiled genome's arrays (`evolve.runtime.neat.FIELDS`), whose activation and
  aggregation codes index the two name lists;
- `head`: `{"kind": "binary", "start": S, "threshold": T}`, `{"kind": "categorical", "start":
  S, "n": N}`, or `{"kind": K}` for K in `squashed_box`, `clipped_box`, `raw_box`, `unit_box`,
  with arrays `action_low` and `action_high` (see `evolve.runtime.heads`);
- `champion`: where it came from (run, algorithm, generation, fitness, held-out return).

Anything else, or anything of another shape, dtype or value, is refused by `PolicyFileError`,
one line naming the file and what is wrong with it.
"""

import json
import os
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from evolve.runtime import heads, mlp, neat
from evolve.runtime.observations import normalized

FORMAT = "evolve-policy"
FORMAT_VERSION = 1
META = "meta"
"""The archive member holding the JSON metadata."""


class PolicyFileError(ValueError):
    """A file that is not a policy file this evolve reads (the message names the file)."""


def encode_meta(meta: dict[str, Any]) -> np.ndarray:
    """Metadata as the uint8 array of its JSON."""
    return np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8)


class _Reader:
    """A policy file's arrays and metadata, checked as they are read; errors name the file."""

    def __init__(self, path: Path, arrays: dict[str, np.ndarray]) -> None:
        self.path = path
        self.arrays = arrays
        self.used = {META}

    def fail(self, problem: str) -> PolicyFileError:
        return PolicyFileError(f"{self.path}: {problem}")

    def field(self, table: Any, key: str, kind: type | tuple[type, ...], where: str) -> Any:
        """`table[key]`, which must be of `kind` (a bool is not a number here)."""
        value = table.get(key) if isinstance(table, dict) else None
        if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
            raise self.fail(f"{where}.{key} = {value!r}: not a valid value")
        return value

    def table(self, meta: dict[str, Any], key: str) -> dict[str, Any]:
        """`meta[key]`, which must be a JSON object."""
        value = meta.get(key)
        if not isinstance(value, dict):
            raise self.fail(f"{key} = {value!r}: not a JSON object")
        return value

    def array(
        self, name: str, shape: tuple[int, ...], dtypes: tuple[type, ...], finite: bool = True
    ) -> np.ndarray:
        """Array `name`, of that shape and one of those dtypes (and finite, unless not asked)."""
        value = self.arrays.get(name)
        if value is None:
            raise self.fail(f"array {name} is missing")
        if value.shape != shape or value.dtype not in dtypes:
            expected = " or ".join(np.dtype(d).name for d in dtypes)
            raise self.fail(
                f"array {name} is {value.dtype} shaped {value.shape}, expected {expected} "
                f"shaped {shape}"
            )
        if finite and not np.isfinite(value).all():
            raise self.fail(f"array {name} holds {value[~np.isfinite(value)][0]}: must be finite")
        self.used.add(name)
        return value


def _read_archive(path: Path) -> dict[str, np.ndarray]:
    try:
        loaded = np.load(path, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise PolicyFileError(f"{path}: not a policy file (one .npy array, not an archive)")
        with loaded as archive:
            arrays = {name: archive[name] for name in archive.files}
    except FileNotFoundError:
        raise PolicyFileError(f"{path}: no such policy file") from None
    except IsADirectoryError:
        raise PolicyFileError(f"{path}: is a directory, not a policy file") from None
    except PolicyFileError:
        raise
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise PolicyFileError(f"{path}: not a policy file, or a truncated one ({exc})") from None
    except MemoryError:  # an array header declaring more than the file could hold
        raise PolicyFileError(f"{path}: declares arrays too large to load") from None
    for name, value in arrays.items():
        if not isinstance(value, np.ndarray):
            raise PolicyFileError(f"{path}: member {name!r} is not an .npy array")
    return arrays


def _meta(reader: _Reader) -> dict[str, Any]:
    raw = reader.arrays.get(META)
    if raw is None or raw.dtype != np.uint8 or raw.ndim != 1:
        raise reader.fail(f"not a policy file (no {META} array of JSON bytes)")
    try:
        meta = json.loads(raw.tobytes().decode())
    except (ValueError, UnicodeDecodeError, RecursionError):
        raise reader.fail(f"{META} is not valid JSON") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise reader.fail(f"not a policy file ({META} does not say format {FORMAT!r})")
    if meta.get("format_version") != FORMAT_VERSION:
        raise reader.fail(
            f"policy file format version {meta.get('format_version')!r}; this evolve reads "
            f"version {FORMAT_VERSION}"
        )
    return meta


Forward = Callable[[np.ndarray], np.ndarray]
"""Network outputs `(1, n, n_outputs)` of what the policy sees `(1, n, obs_dim)`, in its dtype."""


def _mlp(reader: _Reader, table: dict[str, Any], obs_dim: int) -> tuple[Forward, int]:
    sizes = reader.field(table, "sizes", list, "network")
    if len(sizes) < 2 or not all(isinstance(s, int) and s >= 1 for s in sizes):
        raise reader.fail(f"network.sizes = {sizes!r}: not a list of layer sizes")
    if sizes[0] != obs_dim:
        raise reader.fail(f"network.sizes starts at {sizes[0]}, the observation has {obs_dim}")
    activation = reader.field(table, "activation", str, "network")
    if activation not in mlp.ACTIVATIONS:
        raise reader.fail(f"network.activation = {activation!r}: unknown")
    shapes = list(zip(sizes[:-1], sizes[1:], strict=True))
    first = reader.array("weight_0", shapes[0], (np.float32, np.float64))
    dtype = first.dtype.type  # every layer's, float32 (or float64: `policy.precision`)
    layers = [
        (
            np.ascontiguousarray(reader.array(f"weight_{k}", (i, o), (dtype,))[None]),
            reader.array(f"bias_{k}", (o,), (dtype,))[None, None],
        )
        for k, (i, o) in enumerate(shapes)
    ]
    return (lambda seen: mlp.outputs(layers, activation, seen)), sizes[-1]


def _neat(reader: _Reader, table: dict[str, Any], obs_dim: int) -> tuple[Forward, int]:
    if reader.field(table, "n_inputs", int, "network") != obs_dim:
        raise reader.fail(f"network.n_inputs = {table['n_inputs']}, the observation has {obs_dim}")
    arrays = {}
    for name in neat.FIELDS:
        value = reader.arrays.get(name)
        shape = (-1,) if value is None else value.shape
        arrays[name] = reader.array(name, shape[:1], (neat.DTYPES.get(name, np.int64),))
    for key, names in (
        ("activations", neat.ACTIVATION_NAMES),
        ("aggregations", neat.AGGREGATION_NAMES),
    ):
        listed = reader.field(table, key, list, "network")
        unknown = [n for n in listed if n not in names]
        if unknown:
            raise reader.fail(f"network.{key}: unknown {unknown[0]!r}")
        codes = arrays[key[:-1]]
        if np.any((codes < 0) | (codes >= len(listed))):
            raise reader.fail(f"array {key[:-1]} holds a code beyond network.{key}")
        arrays[key[:-1]] = np.array([names.index(n) for n in listed], dtype=np.int64)[codes]
    try:
        network = neat.Network(obs_dim, arrays)
    except ValueError as exc:
        raise reader.fail(str(exc)) from None
    return (lambda seen: network.outputs(seen[0])[None]), len(arrays["output_col"])


def _head(
    reader: _Reader, table: dict[str, Any], n_outputs: int
) -> Callable[[np.ndarray], np.ndarray]:
    kind = reader.field(table, "kind", str, "head")
    if kind in ("binary", "categorical"):
        start = reader.field(table, "start", int, "head")
        if kind == "binary":
            threshold = float(reader.field(table, "threshold", (int, float), "head"))
            expected = 1
        else:
            expected = reader.field(table, "n", int, "head")
        if n_outputs != expected:
            raise reader.fail(f"a {kind} head of {expected} outputs on a network of {n_outputs}")
        if kind == "binary":
            return lambda z: heads.binary(z, start, threshold)
        return lambda z: heads.categorical(z, start)
    dtype = {
        "squashed_box": np.float32,
        "clipped_box": np.float32,
        "raw_box": np.float32,
        "unit_box": np.float64,
    }
    if kind not in dtype:
        raise reader.fail(f"head.kind = {kind!r}: unknown")
    low, high = (
        reader.array(name, (n_outputs,), (dtype[kind],)) for name in ("action_low", "action_high")
    )
    if np.any(low > high):
        raise reader.fail("action_low exceeds action_high")
    if kind == "squashed_box":
        span = high - low
        return lambda z: heads.squashed_box(z, low, span)
    if kind == "raw_box":
        return heads.raw_box
    box = heads.clipped_box if kind == "clipped_box" else heads.unit_box
    return lambda z: box(z, low, high)


def _filter(reader: _Reader, table: Any, obs_dim: int) -> Callable[[np.ndarray], np.ndarray]:
    if table is None:
        return lambda obs: obs.astype(np.float32, copy=False)
    clip = float(reader.field(table, "clip", (int, float), "filter"))
    if not clip >= 0:
        raise reader.fail(f"filter.clip = {clip}: must be >= 0")
    mean = reader.array("obs_mean", (obs_dim,), (np.float64, np.float32))
    std = reader.array("obs_std", (obs_dim,), (mean.dtype.type,), finite=False)
    if not np.all(std > 0):
        raise reader.fail("array obs_std holds a value <= 0 or NaN: must be > 0")
    return lambda obs: normalized(obs, mean, std, clip)


class LoadedPolicy:
    """A policy file as a function of raw observations: its greedy actions, as its champion's.

    Attributes:
        path: the file.
        env: the env id it was evolved on.
        env_kwargs: the keywords the run made its env with.
        max_episode_steps: the run's episode step limit.
        meta: the file's whole metadata (see the module's docstring).
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        reader = _Reader(path, _read_archive(path))
        self.meta = meta = _meta(reader)
        self.env = reader.field(meta, "env", str, "meta")
        self.env_kwargs = reader.table(meta, "env_kwargs")
        self.max_episode_steps = reader.field(meta, "max_episode_steps", int, "meta")
        if self.max_episode_steps < 1:
            raise reader.fail(f"max_episode_steps = {self.max_episode_steps}: must be >= 1")
        observation = reader.table(meta, "observation")
        self.obs_dim = reader.field(observation, "dim", int, "observation")
        dtype = reader.field(observation, "dtype", str, "observation")
        if self.obs_dim < 1 or dtype not in ("float32", "float64"):
            raise reader.fail(f"observation = {observation!r}: not a dim >= 1 and a float dtype")
        self._dtype = np.dtype(dtype)
        network = reader.table(meta, "network")
        builders = {"mlp": _mlp, "neat": _neat}
        kind = reader.field(network, "kind", str, "network")
        if kind not in builders:
            raise reader.fail(f"network.kind = {kind!r}: unknown")
        self._forward, n_outputs = builders[kind](reader, network, self.obs_dim)
        self._head = _head(reader, reader.table(meta, "head"), n_outputs)
        self._filter = _filter(reader, meta.get("filter"), self.obs_dim)
        unknown = sorted(set(reader.arrays) - reader.used)
        if unknown:
            raise reader.fail(f"an array {unknown[0]} that no policy file of this kind has")

    def __call__(self, observation: Any) -> Any:
        """The action for one observation `(obs_dim,)`, or actions for a batch `(n, obs_dim)`."""
        obs = np.asarray(observation, dtype=self._dtype)
        if obs.shape[-1:] != (self.obs_dim,) or obs.ndim > 2:
            raise ValueError(
                f"expected observations shaped ({self.obs_dim},) or (n, {self.obs_dim})"
            )
        seen = self._filter(obs.reshape(-1, self.obs_dim)[None])
        with np.errstate(all="ignore"):
            actions = self._head(self._forward(seen))[0]
        if obs.ndim == 1:
            single = actions[0]
            return int(single) if single.ndim == 0 else single
        return actions


def load_policy(path: str | os.PathLike[str]) -> LoadedPolicy:
    """The policy file at `path` as a callable; `PolicyFileError` naming the file if it is bad."""
    return LoadedPolicy(Path(path))
