"""Saved state on disk: one file per record, written atomically, read back without unpickling.

A record file is one line of JSON metadata, a newline, then an `.npz` archive of arrays. The JSON
holds `format` ("evolve"), `format_version`, `kind` ("champion", "checkpoint"), `sha256` and the
record's own fields.

The SHA-256 covers the canonical JSON of the metadata (without the checksum) and the npz bytes, so
a truncated, altered or empty file is detected. Arrays are read with `allow_pickle=False`, and the
metadata with `json`: a planted file can never execute code. Every write goes to a temp file in the
same directory, is fsynced, moved into place with `os.replace`, and the directory is fsynced, so a
crash at any instant leaves either the old file or the new one.

Reading trusts nothing: the file is opened by `safe_files` (a regular file, no symlink, at most
`MAX_BYTES`); the JSON must parse (depth and size included) to an object; and the archive is
checked member by member before any array is built: stored, not compressed (evolve writes no
compressed member, so nothing can inflate), a plain dtype (numbers, booleans, strings: never
objects), and a declared shape whose bytes are exactly the member's data. So loading a file
never takes much more memory than the file's own size.
"""

import hashlib
import io
import json
import math
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from evolve import safe_files
from evolve.core.rundir import CHAMPION_FILE
from evolve.errors import ArgumentError, UsageError

FORMAT_VERSION = 1
MAX_BYTES = 1 << 30
"""The largest record file read (1 GiB): far above any run's checkpoint, bounding a planted one."""
_DTYPE_KINDS = "biufcSU"  # booleans, integers, floats, complex numbers, strings: never objects


class CorruptFile(UsageError):
    """A record file that is missing, truncated, altered or not ours."""


def atomic_write(path: Path, data: bytes, mode: int | None = None) -> None:
    """Write `data` to `path` so that readers see the old or the new content, never a mix.

    `mode`: the file's permission bits (default: the temp file's own, 0o600).
    """
    directory = path.parent
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            if mode is not None:
                os.fchmod(f.fileno(), mode)
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_directory(directory)


def write_output(path: Path, data: bytes) -> None:
    """Write a file the user asked for (a figure, a GIF) atomically, as `open()` would mode it.

    A full disk or a file-size limit then leaves the previous file intact, never a truncated one.
    """
    umask = os.umask(0o022)  # reading the umask means setting it; put back at once
    os.umask(umask)
    atomic_write(path, data, mode=0o666 & ~umask)


def write_out(out: Path, data: bytes) -> None:
    """Write an output file (its folder made if needed) atomically: never left half-written.

    Raises:
        ArgumentError: it cannot be written (no permission, a full disk, a file-size limit).
    """
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        write_output(out, data)
    except OSError as exc:
        raise ArgumentError("out", out, f"cannot write: {exc.strerror or exc}") from exc


def fsync_directory(directory: Path) -> None:
    """Make a directory's entries (new, replaced or removed files) durable."""
    dir_fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def _canonical(meta: dict[str, Any]) -> bytes:
    return json.dumps(meta, sort_keys=True, separators=(",", ":")).encode()


def encode(kind: str, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> bytes:
    """The bytes of a record file."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)  # type: ignore[arg-type]
    payload = buffer.getvalue()
    header = {"format": "evolve", "format_version": FORMAT_VERSION, "kind": kind, **meta}
    digest = hashlib.sha256(_canonical(header) + b"\n" + payload).hexdigest()
    return _canonical({**header, "sha256": digest}) + b"\n" + payload


def save(path: Path, kind: str, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    """Write a record file atomically."""
    atomic_write(path, encode(kind, arrays, meta))


def _header(line: bytes) -> Any:
    """The parsed JSON of a header line, or None if it is not valid JSON."""
    try:
        return json.loads(line)
    except (ValueError, UnicodeDecodeError, RecursionError):  # bad JSON, huge ints, deep nesting
        return None


def _where(path: Path, info: zipfile.ZipInfo) -> str:
    return f"{path}: array {info.filename.removesuffix('.npy')!r}"


def _member(path: Path, archive: zipfile.ZipFile, info: zipfile.ZipInfo) -> np.ndarray:
    """One `.npy` member, checked before its array is built (see the module's docstring)."""
    where = _where(path, info)
    with archive.open(info) as member:
        version = np.lib.format.read_magic(member)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(member)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(member)
        else:
            raise ValueError(f"npy format version {version}")
        if dtype.hasobject or dtype.kind not in _DTYPE_KINDS:
            raise CorruptFile(f"{where}: dtype {dtype} (evolve stores numbers and strings only)")
        size = math.prod(shape) * dtype.itemsize  # a Python int: no overflow
        data = info.file_size - member.tell()
        if size != data:
            raise CorruptFile(
                f"{where}: declares shape {shape} of {dtype} ({size} bytes), holds {data}"
            )
        flat = np.frombuffer(member.read(data), dtype=dtype).copy()
    return flat.reshape(shape, order="F" if fortran else "C")


def _arrays(path: Path, payload: bytes) -> dict[str, np.ndarray]:
    """The arrays of a record's npz archive, each member checked before it is read."""
    try:
        with zipfile.ZipFile(io.BytesIO(payload)) as archive:
            members = archive.infolist()
            for info in members:
                if info.compress_type != zipfile.ZIP_STORED:
                    raise CorruptFile(
                        f"{_where(path, info)}: compressed (evolve writes uncompressed arrays only)"
                    )
            if sum(info.file_size for info in members) > len(payload):
                raise CorruptFile(f"{path}: its arrays declare more bytes than the file holds")
            return {
                info.filename.removesuffix(".npy"): _member(path, archive, info) for info in members
            }
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise CorruptFile(f"{path}: unreadable arrays: {exc}") from exc


def load(path: Path, kind: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read and verify a record file; raises `CorruptFile` naming the file and the problem."""
    try:
        data = safe_files.read_bytes(path, MAX_BYTES)
    except safe_files.UnsafeFile as exc:
        raise CorruptFile(str(exc)) from exc
    line, newline, payload = data.partition(b"\n")
    header = _header(line) if newline else None
    if not isinstance(header, dict) or header.get("format") != "evolve":
        raise CorruptFile(f"{path}: not an evolve file (empty, truncated or foreign)")
    if header.get("format_version") != FORMAT_VERSION or header.get("kind") != kind:
        raise CorruptFile(
            f"{path}: expected a {kind} of format version {FORMAT_VERSION}, found "
            f"{header.get('kind')} version {header.get('format_version')}"
        )
    digest = header.pop("sha256", None)
    if hashlib.sha256(_canonical(header) + b"\n" + payload).hexdigest() != digest:
        raise CorruptFile(f"{path}: checksum mismatch (truncated or altered)")
    return _arrays(path, payload), header


def save_champion(run_dir: Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    """Save the champion (its arrays: MLP parameters or a compiled genome) with its metadata."""
    save(run_dir / CHAMPION_FILE, "champion", arrays, meta)


def load_champion(run_dir: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The champion's arrays and metadata; `UsageError` when there is none yet."""
    path = run_dir / CHAMPION_FILE
    if not path.exists() and not path.is_symlink():
        raise UsageError(f"run {run_dir.name} has no champion yet ({path} missing)")
    return load(path, "champion")
