"""The retry loop both pools share: tasks over workers that may die, hang or vanish.

A pool (`pool.WorkerPool`, `ray_backend.RayPool`) offers numbered slots, each a worker that runs one
task at a time; it says how to start a task on a slot, how to wait for results and how to stop an
overrunning worker. `run_tasks` keeps every free slot busy, gives a task whose worker was lost or
killed to the next free slot, at most `retries` more times, then raises `TaskLost`. Tasks are pure
functions of their arguments, so a retried task returns exactly what the first attempt would have,
and the results come back in task order whichever worker ran them.
"""

import logging
import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, Protocol, TypeVar, cast

from evolve.errors import RunFailure

T = TypeVar("T")  # what a task returns


class TaskLost(RunFailure):
    """A task killed or hung its worker more times than the retries allow."""

    def __init__(self, index: int, attempts: int, reason: str) -> None:
        super().__init__(index, attempts, reason)
        self.index, self.attempts, self.reason = index, attempts, reason

    def __str__(self) -> str:
        return f"task {self.index} failed {self.attempts} times: {self.reason}"


@dataclass(frozen=True)
class Done(Generic[T]):
    """A task's result."""

    value: T


@dataclass(frozen=True)
class Lost:
    """A task that did not come back, and why (its worker died, or its node or result was lost)."""

    reason: str


class Slots(Protocol):
    """What a pool gives the scheduler: numbered workers that run one task at a time."""

    def free(self) -> Sequence[int]:
        """Slots whose worker can take a task now (the scheduler skips those it gave one)."""
        ...

    def submit(self, slot: int, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
        """Start `fn(*args)` on the slot's worker."""
        ...

    def wait(self, busy: Sequence[int], wake: float) -> dict[int, Done[Any] | Lost]:
        """What came back from the `busy` slots by `wake` (monotonic seconds) or sooner.

        Raises:
            Exception: whatever a task raised, re-raised here.
        """
        ...

    def stop(self, slot: int) -> str:
        """Kill the slot's worker, whose task overran the deadline; what was killed, in words."""
        ...

    def recover(self, slot: int) -> None:
        """The slot's task did not come back: make the slot's worker fit for another task."""
        ...


def run_tasks(
    slots: Slots,
    fn: Callable[..., T],
    tasks: Sequence[tuple[Any, ...]],
    deadline: float,
    retries: int,
    log: logging.Logger,
    on_result: Callable[[int, T], None] | None = None,
) -> list[T]:
    """`[fn(*args) for args in tasks]`, spread over the slots, in task order.

    `on_result(index, result)` is called as each task's result arrives; each retry is a warning on
    `log`.

    Raises:
        TaskLost: a task lost its worker, or overran `deadline` seconds, `retries + 1` times.
        Exception: whatever a task raised, re-raised here.
    """
    results: list[T | None] = [None] * len(tasks)
    pending = deque(range(len(tasks)))
    attempts = [0] * len(tasks)
    running: dict[int, tuple[int, float]] = {}  # slot: (task, when it started)
    done = 0
    while done < len(tasks):
        for slot in slots.free():
            if pending and slot not in running:
                task = pending.popleft()
                slots.submit(slot, fn, tasks[task])
                running[slot] = task, time.monotonic()
        wake = min((started + deadline for _, started in running.values()), default=math.inf)
        outcomes = slots.wait(list(running), wake)
        for slot, (task, started) in list(running.items()):
            outcome = outcomes.get(slot)
            if outcome is None and time.monotonic() - started > deadline:
                outcome = Lost(f"no result within the {deadline:g} s deadline ({slots.stop(slot)})")
            if outcome is None:
                continue
            del running[slot]
            if isinstance(outcome, Done):
                results[task] = outcome.value
                done += 1
                if on_result is not None:
                    on_result(task, outcome.value)
                continue
            slots.recover(slot)
            attempts[task] += 1
            if attempts[task] > retries:
                raise TaskLost(task, attempts[task], outcome.reason)
            log.warning("task %d: %s; retrying", task, outcome.reason)
            pending.appendleft(task)
    return cast("list[T]", results)  # every slot filled
