"""Evaluation on Ray: actors that keep their envs between generations, on one machine or a cluster.

`RayPool` has the interface of `pool.WorkerPool` (`map`, `kill`, `close`, `TaskLost` after the
retries) and shares its retry loop (`scheduler.run_tasks`). Each actor runs the pool's initializer
once (evaluation's module-global `Worker`: envs and policy layout) and then plays chunks; `map` keeps
every actor busy, giving the next chunk to whichever finished (`ray.wait`), and returns the results
in task order. A task is a pure function of its arguments, so the results are bit-identical to the
process backend's.

Faults. Actors hold one CPU each and are created with `max_restarts=-1`: Ray builds a lost worker
(and its envs) again wherever a CPU is free, however often that happens. A chunk whose worker died,
whose node was lost or whose result was lost fails at once (`max_task_retries=0`) and is given to
whichever actor is free next, at most `retries` more times, then `TaskLost`. A chunk that overruns
the deadline has its actor killed (`ray.kill(no_restart=False)`, so Ray restarts it) and is given
again in the same way. Ray's own task retries are not used because they stay with the lost actor:
with its node gone they are all spent within about two seconds, before Ray has even marked the node
dead, and the chunk is lost. A restarted actor takes chunks again once it answers a ping.

Security, as Ray documents it. Token authentication stays on: `RAY_AUTH_MODE=token` is put in the
environment unless it is set already (Ray 2.61 defaults to it), and the token comes from
`RAY_AUTH_TOKEN`, `RAY_AUTH_TOKEN_PATH` or `~/.ray/auth_token` (`ray.init` makes that file for a
private Ray when no token exists). A private Ray is bound to loopback. Ray rewrites 127.0.0.1 into
the machine's routable address, and its servers then listen on every interface, unless it runs in
its local-only mode (its default on macOS and Windows), which `RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`
selects; that is set before Ray is imported, and the node's address is checked after start-up. It is
set too when the cluster address is a loopback one, so that `127.0.0.1:PORT` stays on loopback.
No dashboard is started.

Logs. Workers' `evolve` log records travel back with each result and are handled by the driver's
loggers (so they reach `run.log`, as the process pool's do); Ray's own driver-side messages go to
the `evolve.ray` logger instead of stdout and stderr.
"""

import logging
import os
import re
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, TypeVar

from evolve.errors import RunFailure, UsageError, install_hint
from evolve.evaluation import ray_start
from evolve.evaluation.scheduler import Done, Lost, run_tasks

log = logging.getLogger("evolve.ray")
T = TypeVar("T")  # what a task returns

LOOPBACK_HOSTS = frozenset({"127.0.0.1", "localhost", "::1"})
LOCAL_ONLY_VAR = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"  # "0": Ray's local-only mode (loopback)
AUTH_MODE_VAR = "RAY_AUTH_MODE"
PING_INTERVAL = 0.5  # seconds between readiness checks of an actor that is being restarted
MIN_WAIT_FOR_WORKERS = 120.0  # seconds with no actor ready before giving up (at least)
STARTUP_WAIT = 60.0  # seconds to wait for every actor to be built before the first task


def split_address(address: str) -> tuple[str, int]:
    """`HOST:PORT` (or `[IPv6]:PORT`) as (host, port); `UsageError` if it is not one.

    >>> split_address("127.0.0.1:6379")
    ('127.0.0.1', 6379)
    >>> split_address("[::1]:6379")
    ('::1', 6379)
    """
    host, sep, port = address.rpartition(":")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UsageError(f"evaluation.ray_address = {address!r}: not HOST:PORT")
    return host, int(port)


class _Records(logging.Handler):
    """An actor's `evolve` log records since the last task, made picklable, to send back."""

    def __init__(self, process_name: str) -> None:
        super().__init__(logging.DEBUG)
        self.process_name = process_name
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        record.msg, record.args = record.getMessage(), None
        if record.exc_info:
            record.exc_text = logging.Formatter().formatException(record.exc_info)
            record.exc_info = None
        record.processName = self.process_name
        self.records.append(record)

    def take(self) -> list[logging.LogRecord]:
        records, self.records = self.records, []
        return records


class _Actor:
    """One Ray worker process: `initializer(*initargs)` once, then `run(fn, args)` per task."""

    def __init__(self, initializer: Callable[..., None], initargs: tuple[Any, ...]) -> None:
        import ray

        node = ray.get_runtime_context().get_node_id()[:8]
        self._records = _Records(f"RayWorker-{node}-{os.getpid()}")
        logger = logging.getLogger("evolve")
        logger.setLevel(logging.DEBUG)
        logger.propagate = False
        logger.addHandler(self._records)
        self._error: Exception | None = None
        try:
            initializer(*initargs)
        except Exception as exc:  # reported with the first task, where the caller can raise it
            self._error = exc

    def ready(self) -> int:
        """The process id, once the actor is built (a ping)."""
        return os.getpid()

    def run(
        self, fn: Callable[..., Any], args: tuple[Any, ...]
    ) -> tuple[bool, Any, list[logging.LogRecord]]:
        """(True, fn(*args), log records), or (False, the exception raised, log records)."""
        if self._error is not None:
            return False, self._error, self._records.take()
        try:
            value = fn(*args)
        except Exception as exc:  # the task's own error: the caller decides what it means
            return False, exc, self._records.take()
        return True, value, self._records.take()


@dataclass
class _Slot:
    """An actor and what it is doing: building or restarting (not ready), idle, or a task."""

    actor: Any
    ready: bool = False
    ping: Any = None  # the ObjectRef of a pending readiness check
    ping_at: float = 0.0  # when to send the next check
    ref: Any = None  # the ObjectRef of the task's result


class _ToLog(logging.Handler):
    """Ray's driver-side log records, re-emitted on `evolve.ray`."""

    def emit(self, record: logging.LogRecord) -> None:
        log.log(record.levelno, "ray: %s", record.getMessage())


def _describe(exc: BaseException) -> str:
    """A Ray system error in one short line.

    >>> _describe(RuntimeError("The actor 0f1e is unavailable: RpcError: Socket closed. "
    ...                        "The task may or may not have been executed on the actor."))
    'Ray worker lost (RuntimeError: RpcError: Socket closed)'
    """
    text = " ".join(str(exc).split())
    text = re.sub(r"^The actor [0-9a-f]+ (is unavailable|died[^:]*): ", "", text)
    text = text.split(" The task may or may not", 1)[0].rstrip(".")
    text = text if len(text) <= 160 else text[:157] + "..."
    return f"Ray worker lost ({type(exc).__name__}: {text})"


def _unmasked(call: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """`call(*args, **kwargs)`, a Ray call that waits, re-raising a signal handler's interrupt.

    Ray's Cython waits turn an exception raised by a signal handler while they wait (Ctrl-C's
    `KeyboardInterrupt`, the session's `GenerationAbandoned`) into a `SystemError` caused by it.
    """
    try:
        return call(*args, **kwargs)
    except SystemError as exc:
        cause = exc.__cause__
        if cause is not None and not isinstance(cause, Exception):
            raise cause from None
        raise


@contextmanager
def _environment(values: dict[str, str | None]) -> Iterator[None]:
    """Set (or, for None, keep) environment variables for the block, then put back what was there."""
    saved = {name: os.environ.get(name) for name in values}
    for name, value in values.items():
        if value is not None:
            os.environ[name] = value
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


@contextmanager
def _signal_handlers_kept(ray: Any) -> Iterator[None]:
    """Keep the caller's SIGINT and SIGTERM handlers through `ray.init`.

    Ray installs a SIGTERM handler of its own as it starts, which exits with code 15 at once (no
    checkpoint, no message): it is not let to, and whatever else changes them is undone.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    utils = ray._private.utils
    install, utils.set_sigterm_handler = utils.set_sigterm_handler, lambda handler: None
    try:
        yield
    finally:
        utils.set_sigterm_handler = install
        for signum, handler in saved.items():
            if handler is not None:
                signal.signal(signum, handler)


class RayPool:
    """Ray actors that each run `initializer(*initargs)` once, then evaluate tasks.

    Args:
        workers: actors on a private local Ray (its CPUs); ignored when joining a cluster, which
            gets one actor per CPU it has.
        initializer: module-level function building the worker state in each actor process.
        initargs: its arguments.
        retries: how many more times a task is given after its worker died, its node was lost or
            it overran the deadline.
        address: "" for a private local Ray bound to loopback, or the `HOST:PORT` of a cluster's
            head node to join.

    Attributes:
        workers: the number of actors.
    """

    def __init__(
        self,
        workers: int,
        initializer: Callable[..., None],
        initargs: tuple[Any, ...] = (),
        retries: int = 2,
        address: str = "",
    ) -> None:
        self.retries = retries
        self.address = address
        self._slots: list[_Slot] = []
        self._patience = MIN_WAIT_FOR_WORKERS  # seconds with no actor ready before giving up
        self._owns_ray = False
        self._ray: Any = None
        self._ray_logger: logging.Logger | None = None
        self._ray_handler = _ToLog()
        self._ray_propagate = True
        self._saved_print: Any = None
        loopback = not address or split_address(address)[0] in LOOPBACK_HOSTS
        if address:
            ray_start.check_head(address, *split_address(address))
        env: dict[str, str | None] = {
            AUTH_MODE_VAR: None if AUTH_MODE_VAR in os.environ else "token",
            LOCAL_ONLY_VAR: "0" if loopback else None,
        }
        try:
            with _environment(env), ray_start.signals_work("Ray was starting"):
                try:
                    import ray
                except ImportError as exc:  # imported here, once the environment is set
                    raise UsageError(
                        f"--backend ray needs Ray: {install_hint('ray')} ({exc})"
                    ) from exc
                self._ray = ray
                if os.environ.get(AUTH_MODE_VAR, "").lower() == "disabled":
                    log.warning("RAY_AUTH_MODE=disabled: Ray's token authentication is off")
                if ray.is_initialized():
                    log.info("using the Ray this process is already connected to")
                else:
                    self._init(workers)
                self._capture_ray_logs()
                if self._owns_ray and not address:
                    self._check_loopback()
                self.workers = (
                    workers if not address else int(ray.cluster_resources().get("CPU", 0))
                )
                if self.workers < 1:
                    raise RunFailure(f"the Ray cluster at {address} has no CPUs")
                self._actor_class = ray.remote(num_cpus=1, max_restarts=-1, max_task_retries=0)(
                    _Actor
                )
                self._initializer, self._initargs = initializer, initargs
                self._slots = [_Slot(self._new_actor()) for _ in range(self.workers)]
                self._unavailable_since: float | None = time.monotonic()
                self._await_actors(STARTUP_WAIT)
        except BaseException:
            self.close()
            raise
        log.info("Ray: %d actors on %s", self.workers, address or "a private local Ray (127.0.0.1)")

    # -- start-up ---------------------------------------------------------------------------

    def _init(self, workers: int) -> None:
        ray = self._ray
        common = dict(log_to_driver=False, configure_logging=False, ignore_reinit_error=True)
        try:
            with _signal_handlers_kept(ray):
                if self.address:
                    ray.init(address=self.address, **common)
                else:
                    ray.init(
                        address="local",
                        num_cpus=workers,
                        include_dashboard=False,
                        _node_ip_address="127.0.0.1",
                        **common,
                    )
        except Exception as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            if self.address:
                raise UsageError(
                    f"evaluation.ray_address = {self.address!r}: cannot join that Ray cluster: "
                    f"{first}"
                ) from exc
            raise RunFailure(f"cannot start a private local Ray: {first}") from exc
        self._owns_ray = True

    def _check_loopback(self) -> None:
        """A private Ray must not listen beyond loopback (Ray imported earlier cannot ensure it)."""
        node_ip = self._ray.util.get_node_ip_address()
        if node_ip != "127.0.0.1":
            raise RunFailure(
                f"the private local Ray would listen on {node_ip}, not only on 127.0.0.1 "
                f"(Ray was imported before evolve could set {LOCAL_ONLY_VAR}=0); "
                "use --ray-address with a cluster you started, or a fresh process"
            )

    def _capture_ray_logs(self) -> None:
        """Ray's records and its workers' error reports go to `evolve.ray`, not stdout/stderr.

        Called after `ray.init(configure_logging=False)`, which empties the `ray` logger's handlers.
        """
        self._ray_logger = logging.getLogger("ray")
        self._ray_propagate = self._ray_logger.propagate
        self._ray_logger.addHandler(self._ray_handler)
        self._ray_logger.propagate = False
        # The driver prints the errors Ray publishes (a worker died, ...) to stdout through this
        # module-level function, whatever log_to_driver says; the pool logs its own one-line
        # warning for each lost task, so Ray's text belongs in the run's log.
        worker_module: Any = getattr(getattr(self._ray, "_private", None), "worker", None)
        if hasattr(worker_module, "print_to_stdstream"):
            self._saved_print = worker_module.print_to_stdstream

            def to_log(data: dict[str, Any], ignore_prefix: bool = False) -> None:
                for line in data.get("lines", []):
                    log.info("ray (%s): %s", data.get("pid", "?"), line)

            worker_module.print_to_stdstream = to_log

    def _release_ray_logs(self) -> None:
        if self._saved_print is not None:
            self._ray._private.worker.print_to_stdstream = self._saved_print
            self._saved_print = None
        if self._ray_logger is not None:
            self._ray_logger.removeHandler(self._ray_handler)
            self._ray_logger.propagate = self._ray_propagate
            self._ray_logger = None

    def _new_actor(self) -> Any:
        return self._actor_class.remote(self._initializer, self._initargs)

    def _await_actors(self, timeout: float) -> None:
        """Wait until every actor is built (or `timeout`), so that all share the first tasks."""
        for slot in self._slots:
            slot.ping = slot.actor.ready.remote()
        pings = [slot.ping for slot in self._slots]
        answered = set(_unmasked(self._ray.wait, pings, num_returns=len(pings), timeout=timeout)[0])
        for slot in self._slots:
            if slot.ping in answered:
                self._pinged(slot)
        waiting = sum(not slot.ready for slot in self._slots)
        if waiting:
            log.warning("%d of %d Ray workers not ready after %g s", waiting, self.workers, timeout)

    # -- evaluation -------------------------------------------------------------------------

    def map(
        self,
        fn: Callable[..., T],
        tasks: Sequence[tuple[Any, ...]],
        deadline: float,
        on_result: Callable[[int, T], None] | None = None,
    ) -> list[T]:
        """`[fn(*args) for args in tasks]`, spread over the actors, in task order.

        `on_result(index, result)` is called as each task's result arrives.

        Raises:
            TaskLost: a task lost its worker (death, node loss, lost result) or overran `deadline`
                seconds, `retries + 1` times.
            RunFailure: no actor was ready for `deadline` seconds (2 minutes at least).
            Exception: whatever a task (or the initializer) raised, re-raised here.
        """
        self._patience = max(deadline, MIN_WAIT_FOR_WORKERS)
        return run_tasks(self, fn, tasks, deadline, self.retries, log, on_result)

    # -- the scheduler's slots (`scheduler.Slots`) -------------------------------------------

    def free(self) -> Sequence[int]:
        """The ready actors; a readiness check goes to each other one that is due for it.

        Raises:
            RunFailure: no actor has been ready for the map's patience.
        """
        now = time.monotonic()
        for slot in self._slots:
            if not slot.ready and slot.ping is None and now >= slot.ping_at:
                slot.ping = slot.actor.ready.remote()
        self._check_available(now)
        return [i for i, slot in enumerate(self._slots) if slot.ready]

    def submit(self, slot: int, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
        """Queue the task on the actor (a task left from a map that raised runs first)."""
        self._slots[slot].ref = self._slots[slot].actor.run.remote(fn, args)

    def wait(self, busy: Sequence[int], wake: float) -> dict[int, Done[Any] | Lost]:
        """Results of the busy actors and answers to readiness checks, until one or `wake`.

        Waits a second at most, so that restarted actors' checks are sent on time.
        """
        ray = self._ray
        now = time.monotonic()
        refs = [self._slots[i].ref for i in busy]
        refs += [s.ping for s in self._slots if s.ping is not None]
        wakes = [wake] + [s.ping_at for s in self._slots if not s.ready and s.ping is None]
        timeout = min(max(0.0, min(wakes) - now), 1.0)
        if refs:
            ready = set(_unmasked(ray.wait, refs, num_returns=1, timeout=timeout)[0])
        else:
            time.sleep(timeout)
            ready = set()
        for slot in self._slots:
            if slot.ping is not None and slot.ping in ready:
                self._pinged(slot)
        return {i: self._outcome(self._slots[i]) for i in busy if self._slots[i].ref in ready}

    def _outcome(self, slot: _Slot) -> Done[Any] | Lost:
        """The slot's arrived result; its log records are handled here, its error re-raised."""
        ray = self._ray
        try:
            ok, value, records = _unmasked(ray.get, slot.ref)
        except ray.exceptions.RayTaskError as exc:  # raised around the task itself
            cause = getattr(exc, "cause", None)
            raise cause if isinstance(cause, Exception) else exc from None
        except ray.exceptions.RayError as exc:
            return Lost(_describe(exc))
        for record in records:
            logging.getLogger(record.name).handle(record)
        if not ok:
            raise value
        slot.ref = None
        return Done(value)

    def stop(self, slot: int) -> str:
        """Kill the actor; Ray restarts it."""
        self._ray.kill(self._slots[slot].actor, no_restart=False)
        return "Ray worker killed"

    def recover(self, slot: int) -> None:
        """Take the actor out of service until it answers a readiness check."""
        state = self._slots[slot]
        state.ref = state.ping = None
        state.ready, state.ping_at = False, time.monotonic()

    def _pinged(self, slot: _Slot) -> None:
        ray = self._ray
        try:
            ray.get(slot.ping)
        except ray.exceptions.ActorDiedError as exc:  # gone for good (killed or its owner died)
            log.warning("%s; starting a new Ray worker", _describe(exc))
            slot.actor = self._new_actor()
            slot.ping_at = time.monotonic()
        except ray.exceptions.RayError:  # not back yet (restarting, node not yet marked dead)
            slot.ping_at = time.monotonic() + PING_INTERVAL
        else:
            slot.ready = True
        slot.ping = None

    def _check_available(self, now: float) -> None:
        """`RunFailure` once no actor has been ready for the map's patience."""
        patience = self._patience
        if any(s.ready for s in self._slots):
            self._unavailable_since = None
        elif self._unavailable_since is None:
            self._unavailable_since = now
        elif now - self._unavailable_since > patience:
            raise RunFailure(
                f"no Ray worker became available within {patience:g} s ({self.workers} asked "
                f"for, one free CPU each, on {self.address or 'the private local Ray'})"
            )

    # -- shutdown ---------------------------------------------------------------------------

    def kill(self) -> None:
        """Kill every actor at once (they are not restarted)."""
        for slot in self._slots:
            try:
                self._ray.kill(slot.actor, no_restart=True)
            except Exception:  # already gone, or Ray itself is going away
                pass

    def close(self) -> None:
        """Kill the actors; shut down the private Ray, or disconnect from the cluster."""
        if self._ray is None:
            return
        self.kill()
        self._slots = []
        if self._owns_ray:
            self._owns_ray = False
            self._ray.shutdown()
        self._release_ray_logs()
