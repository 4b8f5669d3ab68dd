"""The writer's lock of a run directory: one process at a time writes a run.

`run` and `resume` hold an exclusive `flock` on the run's `run.lock` for as long as they write the
run, with their PID in the file; a second writer is refused at once (`UsageError`, exit 2) naming
the run and that PID. Readers (`list`, `plot`, `evaluate`, `replay`, `load_run`) never take it.

A flock belongs to the open file, so the kernel drops it when the writer dies, SIGKILL included:
a stale lock cannot block. Every copy of the descriptor holds it too, so none may outlive the
writer: the descriptor is close-on-exec (processes that exec, as Ray's do, never get it), and a
forked child (a pool worker) closes its copy at once, without unlocking (that would unlock the
writer too). The file stays when the writer ends; only the flock counts.
"""

import fcntl
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from evolve import safe_files
from evolve.core.rundir import LOCK_FILE
from evolve.errors import UsageError

_held: set[int] = set()  # descriptors of the locks this process holds


def _close_in_child() -> None:
    for fd in _held:
        os.close(fd)
    _held.clear()


os.register_at_fork(after_in_child=_close_in_child)


def _holder(fd: int) -> str:
    """The PID a lock file names (its writer may be just writing it: wait a little for it)."""
    for _ in range(50):
        text = os.pread(fd, 32, 0).decode(errors="replace").strip()
        if text.isdigit():
            return f"process {text}"
        time.sleep(0.01)
    return "another process"


@contextmanager
def writing(run_dir: Path) -> Iterator[None]:
    """Hold the run's writer lock while the block runs; `UsageError` if another process holds it."""
    path = run_dir / LOCK_FILE
    fd = safe_files.open_lock(path)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = _holder(fd)
        os.close(fd)
        raise UsageError(
            f"run {run_dir.name} is being written by {holder} (it holds {path}); "
            "wait for it to end, or stop it first"
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    _held.add(fd)
    try:
        yield
    finally:
        _held.discard(fd)
        os.close(fd)
