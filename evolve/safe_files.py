"""Opening files of a run directory without trusting them: regular files only, bounded sizes.

A run directory may hold files that a crash broke or that someone planted. Opening one must never
follow a symlink out of it (appending the log to another file, reading `/dev/zero`), block on a
FIFO, or read without bound. So every file of a run is opened here: with `O_NOFOLLOW` (a symlink
is refused), `O_NONBLOCK` (a FIFO cannot block the open) and `O_CLOEXEC`, then `fstat` accepts a
regular file only, and a read stops at a documented size limit. Each refusal is one `UnsafeFile`
naming the file.
"""

import errno
import io
import os
import stat
from pathlib import Path

from evolve.errors import UsageError

_REFUSED = {
    errno.ELOOP: "is a symbolic link (not followed)",
    errno.EISDIR: "is a directory",
    errno.ENXIO: "is not a regular file (a FIFO or socket)",
    errno.ENOENT: "missing",
}


class UnsafeFile(UsageError):
    """A run file that is missing, not a regular file, a symlink, too big or unreadable."""

    def __init__(self, path: Path, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path = path
        self.problem = problem

    @property
    def missing(self) -> bool:
        """Whether the file does not exist."""
        return self.problem == _REFUSED[errno.ENOENT]


def _open(path: Path, flags: int, named: bool = False) -> int:
    """A descriptor of the regular file at `path`; `UnsafeFile` naming what it is otherwise.

    With `named` (a file the user named on the command line), a symlink is followed and a pipe
    or device opened, waiting for it, as any command-line tool would; a directory is refused.
    """
    flags |= os.O_CLOEXEC | (0 if named else os.O_NOFOLLOW | os.O_NONBLOCK)
    try:
        fd = os.open(path, flags, 0o644)
    except OSError as exc:
        problem = _REFUSED.get(exc.errno or 0, f"cannot open: {exc.strerror}")
        raise UnsafeFile(path, problem) from exc
    mode = os.fstat(fd).st_mode
    if stat.S_ISDIR(mode) or not (named or stat.S_ISREG(mode)):
        os.close(fd)
        what = "a directory" if stat.S_ISDIR(mode) else "not a regular file (a FIFO or device)"
        raise UnsafeFile(path, f"is {what}")
    return fd


def read_bytes(path: Path, limit: int, named: bool = False) -> bytes:
    """The content of a regular file of at most `limit` bytes.

    Args:
        path: the file.
        limit: the most bytes it may hold (a bigger file is refused before it is read, a growing
            one once it passes the limit).
        named: whether the user named the file (see `_open`); not for a run's files.
    """
    fd = _open(path, os.O_RDONLY, named)
    try:
        size = os.fstat(fd).st_size
        if size > limit:
            raise UnsafeFile(path, f"{size} bytes, more than the {limit} such a file may hold")
        chunks, left = [], limit + 1
        while left > 0 and (chunk := os.read(fd, min(left, 1 << 24))):
            chunks.append(chunk)
            left -= len(chunk)
    except OSError as exc:
        raise UnsafeFile(path, f"cannot read: {exc.strerror}") from exc
    finally:
        os.close(fd)
    if left <= 0:
        raise UnsafeFile(path, f"grew past the {limit} bytes such a file may hold")
    return b"".join(chunks)


def open_append(path: Path) -> io.TextIOWrapper:
    """The regular file at `path` (created if missing), opened to append text to."""
    fd = _open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT)
    return os.fdopen(fd, "a", encoding="utf-8", newline="")


def open_lock(path: Path) -> int:
    """A read-write descriptor of the regular file at `path` (created if missing)."""
    return _open(path, os.O_RDWR | os.O_CREAT)
