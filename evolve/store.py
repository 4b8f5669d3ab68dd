"""Files of a run directory, written atomically and read back without unpickling anything.

Arrays go in `.npz` files read with `allow_pickle=False`; their metadata, including a SHA-256 of the
`.npz` bytes and a format version, goes in a JSON file beside them. Every write goes to a temp file
in the same directory, is fsynced, moved into place with `os.replace`, and the directory is fsynced,
so a crash at any instant leaves either the old file or the new one.
"""

import hashlib
import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from evolve.errors import UsageError

CHAMPION = "champion"
FORMAT_VERSION = 1


def atomic_write(path: Path, data: bytes) -> None:
    """Write `data` to `path` so that readers see the old or the new content, never a mix."""
    directory = path.parent
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dir_fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def save_arrays(
    directory: Path, stem: str, arrays: dict[str, np.ndarray], meta: dict[str, Any]
) -> None:
    """Write `stem.npz` then `stem.json` (which carries the npz checksum and the format version)."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)  # type: ignore[arg-type]
    data = buffer.getvalue()
    atomic_write(directory / f"{stem}.npz", data)
    record = {"format_version": FORMAT_VERSION, "sha256": hashlib.sha256(data).hexdigest(), **meta}
    atomic_write(directory / f"{stem}.json", (json.dumps(record, indent=2) + "\n").encode())


def load_arrays(directory: Path, stem: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read and verify what `save_arrays` wrote; raises `UsageError` naming the bad file."""
    meta_path, npz_path = directory / f"{stem}.json", directory / f"{stem}.npz"
    try:
        meta = json.loads(meta_path.read_text())
        data = npz_path.read_bytes()
    except FileNotFoundError as exc:
        raise UsageError(f"{exc.filename}: missing") from exc
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UsageError(f"{meta_path}: unreadable: {exc}") from exc
    if not isinstance(meta, dict) or meta.get("format_version") != FORMAT_VERSION:
        raise UsageError(f"{meta_path}: not an evolve file of format version {FORMAT_VERSION}")
    if hashlib.sha256(data).hexdigest() != meta.get("sha256"):
        raise UsageError(f"{npz_path}: checksum mismatch (truncated or altered)")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    except (ValueError, OSError) as exc:
        raise UsageError(f"{npz_path}: unreadable: {exc}") from exc
    return arrays, meta


def save_champion(run_dir: Path, params: np.ndarray, meta: dict[str, Any]) -> None:
    """Save the champion's parameter vector with its metadata (generation, fitness, ...)."""
    save_arrays(run_dir, CHAMPION, {"params": np.asarray(params, dtype=np.float32)}, meta)


def load_champion(run_dir: Path, n_params: int) -> tuple[np.ndarray, dict[str, Any]]:
    """The champion's parameters, checked against the policy's size."""
    arrays, meta = load_arrays(run_dir, CHAMPION)
    params = arrays.get("params")
    if params is None or params.dtype != np.float32 or params.shape != (n_params,):
        raise UsageError(
            f"{run_dir / (CHAMPION + '.npz')}: not a champion of {n_params} parameters"
        )
    return params, meta
