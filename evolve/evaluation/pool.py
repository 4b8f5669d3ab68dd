"""A process pool that survives its workers: death, hangs and parent loss.

`concurrent.futures.ProcessPoolExecutor` breaks as a whole when one worker dies, and
`multiprocessing.Pool.map` waits forever. Here each worker has its own pipe, so the pool knows which
task each worker runs: a worker that dies (SIGKILL, OOM kill, segfault) or overruns the task
deadline is replaced, and `scheduler.run_tasks` gives its task again, up to `retries` more times.
Workers watch their parent and exit when it is gone.
"""

import logging
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from typing import Any, TypeVar

from evolve.errors import RunFailure
from evolve.evaluation.scheduler import Done, Lost, run_tasks

log = logging.getLogger("evolve.evaluation.pool")
T = TypeVar("T")  # what a task returns
MAX_WAIT = 3600.0  # seconds of one wait for results; a longer deadline is waited for in several


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.2)
    os._exit(1)


def _worker_main(
    conn: Connection, initializer: Callable[..., None], initargs: tuple[Any, ...]
) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the main process decides how to stop
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()
    initializer(*initargs)
    while True:
        message = conn.recv()
        if message is None:
            return
        fn, args = message
        try:
            conn.send((True, fn(*args)))
        except Exception as exc:  # the task's own error: the caller decides what it means
            conn.send((False, exc))


@dataclass
class _Slot:
    process: BaseProcess
    conn: Connection
    busy: bool = False


def _describe_exit(process: BaseProcess) -> str:
    code = process.exitcode
    if code is not None and code < 0:
        return f"worker killed by {signal.Signals(-code).name}"
    return f"worker exited with code {code}"


class WorkerPool:
    """Up to `workers` forked workers, each built once by `initializer(*initargs)`.

    A worker is started when a `map` has a task for it, so a pool never holds more workers than
    the largest map had tasks (`--workers 3000` on a population of 4 starts 4).
    """

    def __init__(
        self,
        workers: int,
        initializer: Callable[..., None],
        initargs: tuple[Any, ...] = (),
        retries: int = 2,
    ) -> None:
        self._context = multiprocessing.get_context("fork")
        self._initializer, self._initargs = initializer, initargs
        self.retries = retries
        self.size = workers
        self._slots: list[_Slot] = []

    def _start(self) -> _Slot:
        parent_conn, child_conn = self._context.Pipe()
        process = self._context.Process(
            target=_worker_main, args=(child_conn, self._initializer, self._initargs), daemon=True
        )
        process.start()
        child_conn.close()
        return _Slot(process, parent_conn)

    def _replace(self, i: int) -> None:
        slot = self._slots[i]
        if slot.process.is_alive():
            slot.process.kill()
        slot.process.join()
        slot.conn.close()
        self._slots[i] = self._start()
        log.warning("worker %d replaced: %s", slot.process.pid, _describe_exit(slot.process))

    def map(
        self,
        fn: Callable[..., T],
        tasks: Sequence[tuple[Any, ...]],
        deadline: float,
        on_result: Callable[[int, T], None] | None = None,
    ) -> list[T]:
        """`[fn(*args) for args in tasks]`, spread over the workers, in task order.

        `on_result(index, result)` is called as each task's result arrives.

        Raises:
            TaskLost: a task killed its worker, or overran `deadline` seconds, `retries + 1` times.
            Exception: whatever a task raised, re-raised here.
        """
        for i, slot in enumerate(self._slots):  # still on a task of a map that raised: abandoned
            if slot.busy:
                self._replace(i)
        while len(self._slots) < min(self.size, len(tasks)):
            self._slots.append(self._start())
        return run_tasks(self, fn, tasks, deadline, self.retries, log, on_result)

    # -- the scheduler's slots (`scheduler.Slots`) -------------------------------------------

    def free(self) -> Sequence[int]:
        """The idle workers."""
        return [i for i, slot in enumerate(self._slots) if not slot.busy]

    def submit(self, slot: int, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
        """Send the task to the worker; one that died while idle is replaced first."""
        for _ in range(2):
            try:
                self._slots[slot].conn.send((fn, args))
            except (BrokenPipeError, OSError):  # it died while idle: replace it, no attempt lost
                self._replace(slot)
                continue
            self._slots[slot].busy = True
            return
        raise RunFailure("cannot start a worker process")

    def wait(self, busy: Sequence[int], wake: float) -> dict[int, Done[Any] | Lost]:
        """Results and deaths of the busy workers, until the first arrives or `wake`."""
        timeout = min(max(0.0, wake - time.monotonic()), MAX_WAIT)  # longer overflows the wait
        slots = [self._slots[i] for i in busy]
        ready = set(wait([s.conn for s in slots] + [s.process.sentinel for s in slots], timeout))
        outcomes: dict[int, Done[Any] | Lost] = {}
        for i, slot in zip(busy, slots, strict=True):
            if slot.conn in ready:
                try:
                    ok, value = slot.conn.recv()
                except (EOFError, OSError):
                    outcomes[i] = Lost(_describe_exit(slot.process))
                    continue
                if not ok:
                    raise value
                slot.busy = False
                outcomes[i] = Done(value)
            elif slot.process.sentinel in ready:
                slot.process.join()
                outcomes[i] = Lost(_describe_exit(slot.process))
        return outcomes

    def stop(self, slot: int) -> str:
        """Kill the worker."""
        self._slots[slot].process.kill()
        return "worker killed"

    def recover(self, slot: int) -> None:
        """Replace the worker by a new one."""
        self._replace(slot)

    def kill(self) -> None:
        """Kill every worker at once."""
        for slot in self._slots:
            if slot.process.is_alive():
                slot.process.kill()

    def close(self) -> None:
        """Ask idle workers to exit, kill busy ones, and wait for all of them."""
        for slot in self._slots:
            try:
                if not slot.busy:
                    slot.conn.send(None)
                else:
                    slot.process.kill()
            except (BrokenPipeError, OSError):
                pass
        for slot in self._slots:
            slot.process.join(timeout=5)
            if slot.process.is_alive():
                slot.process.kill()
                slot.process.join()
            slot.conn.close()
        self._slots = []
