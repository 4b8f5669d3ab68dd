"""The retry loop both pools share, on slots that answer at once (no processes)."""

import logging

import pytest

from evolve.evaluation.scheduler import Done, Lost, TaskLost, run_tasks

log = logging.getLogger("evolve.test")


class Slots:
    """Slots that run a task at once; `losses[args]` is how often that task loses its worker."""

    def __init__(self, n: int, losses: dict[tuple, int]) -> None:
        self.n, self.losses = n, dict(losses)
        self.running: dict[int, tuple] = {}
        self.given: list[tuple[int, tuple]] = []
        self.recovered: list[int] = []

    def free(self):
        return range(self.n)

    def submit(self, slot, fn, args):
        self.running[slot] = (fn, args)
        self.given.append((slot, args))

    def wait(self, busy, wake):
        outcomes = {}
        for slot in busy:
            fn, args = self.running.pop(slot)
            if self.losses.get(args, 0):
                self.losses[args] -= 1
                outcomes[slot] = Lost(f"worker of {args} killed")
            else:
                outcomes[slot] = Done(fn(*args))
        return outcomes

    def stop(self, slot):
        raise AssertionError("no task overruns here")

    def recover(self, slot):
        self.recovered.append(slot)


def test_results_come_back_in_task_order_and_each_arrival_is_reported():
    arrived = []
    results = run_tasks(
        Slots(2, {}), pow, [(2, 1), (2, 2), (2, 3)], 60.0, 0, log, lambda i, r: arrived.append(i)
    )
    assert results == [2, 4, 8] and sorted(arrived) == [0, 1, 2]


def test_a_lost_task_is_given_again_first_and_its_slot_recovered(caplog):
    slots = Slots(1, {(3, 2): 1})
    with caplog.at_level(logging.WARNING, logger="evolve.test"):
        assert run_tasks(slots, pow, [(3, 2), (2, 2)], 60.0, 1, log) == [9, 4]
    assert [args for _, args in slots.given] == [(3, 2), (3, 2), (2, 2)]
    assert slots.recovered == [0]
    assert "task 0: worker of (3, 2) killed; retrying" in caplog.text


def test_a_task_lost_more_often_than_the_retries_allow_is_task_lost():
    with pytest.raises(TaskLost) as lost:
        run_tasks(Slots(2, {(2, 5): 3}), pow, [(1, 1), (2, 5)], 60.0, 2, log)
    assert (lost.value.index, lost.value.attempts) == (1, 3)
    assert lost.value.reason == "worker of (2, 5) killed"
