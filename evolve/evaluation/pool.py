"""A process pool that survives its workers: death, hangs and parent loss.

`concurrent.futures.ProcessPoolExecutor` breaks as a whole when one worker dies, and
`multiprocessing.Pool.map` waits forever. Here each worker has its own pipe, so the pool knows which
task each worker runs: a worker that dies (SIGKILL, OOM kill, segfault) or overruns the task
deadline is replaced, and its task is given again, up to `retries` more times. Tasks are pure
functions of their arguments, so a retried task returns exactly what the first attempt would have.
Workers watch their parent and exit when it is gone.
"""

import logging
import multiprocessing
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from typing import Any, TypeVar, cast

from evolve.errors import RunFailure

log = logging.getLogger("evolve.evaluation.pool")
T = TypeVar("T")  # what a task returns
MAX_WAIT = 3600.0  # seconds of one wait for results; a longer deadline is waited for in several


class TaskLost(RunFailure):
    """A task killed or hung its worker more times than the retries allow."""

    def __init__(self, index: int, attempts: int, reason: str) -> None:
        super().__init__(index, attempts, reason)
        self.index, self.attempts, self.reason = index, attempts, reason

    def __str__(self) -> str:
        return f"task {self.index} failed {self.attempts} times: {self.reason}"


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
        index, fn, args = message
        try:
            conn.send((index, True, fn(*args)))
        except Exception as exc:  # the task's own error: the caller decides what it means
            conn.send((index, False, exc))


@dataclass
class _Slot:
    process: BaseProcess
    conn: Connection
    task: int | None = None
    started: float = 0.0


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
        results: list[T | None] = [None] * len(tasks)
        pending = deque(range(len(tasks)))
        attempts = [0] * len(tasks)
        done = 0
        while len(self._slots) < min(self.size, len(tasks)):
            self._slots.append(self._start())
        while done < len(tasks):
            for i, slot in enumerate(self._slots):
                if slot.task is None and pending:
                    self._give(i, pending.popleft(), fn, tasks)
            busy = [i for i, s in enumerate(self._slots) if s.task is not None]
            now = time.monotonic()
            wake = min(self._slots[i].started + deadline for i in busy)
            timeout = min(max(0.0, wake - now), MAX_WAIT)  # longer overflows the wait call
            ready = set(
                wait(
                    [self._slots[i].conn for i in busy]
                    + [self._slots[i].process.sentinel for i in busy],
                    timeout,
                )
            )
            for i in busy:
                slot = self._slots[i]
                task = slot.task
                if task is None:
                    raise RuntimeError("a busy worker slot has no task")
                reason = None
                if slot.conn in ready:
                    try:
                        index, ok, value = slot.conn.recv()
                    except (EOFError, OSError):
                        reason = _describe_exit(slot.process)
                    else:
                        if not ok:
                            raise value
                        results[index], slot.task = value, None
                        done += 1
                        if on_result is not None:
                            on_result(index, value)
                        continue
                elif slot.process.sentinel in ready:
                    slot.process.join()
                    reason = _describe_exit(slot.process)
                elif time.monotonic() - slot.started > deadline:
                    reason = f"no result within the {deadline:g} s deadline (worker killed)"
                if reason is None:
                    continue
                attempts[task] += 1
                self._replace(i)
                if attempts[task] > self.retries:
                    raise TaskLost(task, attempts[task], reason)
                log.warning("task %d: %s; retrying", task, reason)
                pending.appendleft(task)
        return cast("list[T]", results)  # every slot filled

    def _give(
        self, i: int, task: int, fn: Callable[..., Any], tasks: Sequence[tuple[Any, ...]]
    ) -> None:
        for _ in range(2):
            slot = self._slots[i]
            try:
                slot.conn.send((task, fn, tasks[task]))
            except (BrokenPipeError, OSError):  # it died while idle: replace it, no attempt lost
                self._replace(i)
                continue
            slot.task, slot.started = task, time.monotonic()
            return
        raise RunFailure(f"cannot start a worker process for task {task}")

    def kill(self) -> None:
        """Kill every worker at once."""
        for slot in self._slots:
            if slot.process.is_alive():
                slot.process.kill()

    def close(self) -> None:
        """Ask idle workers to exit, kill busy ones, and wait for all of them."""
        for slot in self._slots:
            try:
                if slot.task is None:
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
