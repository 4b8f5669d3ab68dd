"""Getting Ray started without hanging: a handshake before joining, and signals that always work.

`ray.init(address=...)` at a port that is not a Ray head node (a web server, say) waits in Ray's
C++ code for many minutes, and the main thread, stuck there, never runs Python's signal handlers:
Ctrl-C does nothing. So `check_head` first asks the address for the HTTP/2 answer every gRPC
server (a Ray head node's GCS among them) gives to a client's connection preface, within a few
seconds; and while Ray starts, `signals_work` watches for SIGINT and SIGTERM from a thread, and
ends the process if the main thread has not got to them within a grace period.
"""

import os
import select
import signal
import socket
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from evolve.errors import UsageError

HANDSHAKE_TIMEOUT = 10.0  # seconds for an address to connect and answer as a gRPC server
SIGNAL_GRACE = 10.0  # seconds the main thread has to handle a signal while Ray starts
TLS_VAR = "RAY_USE_TLS"  # with TLS, the handshake is Ray's own to make
# HTTP/2's client connection preface, then an empty SETTINGS frame (RFC 9113, section 3.4).
PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
SETTINGS = 4  # the frame type a server's preface starts with


def _first_frame(host: str, port: int, timeout: float) -> bytes:
    """The first 9 bytes (a frame header) the address answers the preface with."""
    with socket.create_connection((host, port), timeout=timeout) as conn:
        conn.sendall(PREFACE)
        answer = b""
        while len(answer) < 9:
            chunk = conn.recv(9 - len(answer))
            if not chunk:
                break
            answer += chunk
        return answer


def check_head(address: str, host: str, port: int, timeout: float = HANDSHAKE_TIMEOUT) -> None:
    """`UsageError` unless `host:port` answers as a gRPC server within `timeout` seconds.

    Skipped when Ray uses TLS (`RAY_USE_TLS`), whose servers do not speak plain HTTP/2.
    """
    if os.environ.get(TLS_VAR, "").lower() in ("1", "true"):
        return
    where = f"evaluation.ray_address = {address!r}"
    try:
        answer = _first_frame(host, port, timeout)
    except OSError as exc:  # refused, unreachable, or no answer in time
        raise UsageError(f"{where}: cannot reach a Ray head node there ({exc})") from exc
    if len(answer) < 9 or answer[3] != SETTINGS:
        raise UsageError(
            f"{where}: not a Ray head node (it does not answer as a gRPC server: {answer[:40]!r})"
        )


@contextmanager
def signals_work(what: str, grace: float = SIGNAL_GRACE) -> Iterator[None]:
    """While the block runs (Ray starting), SIGINT and SIGTERM end the process within `grace` s.

    The main thread handles a signal as usual when it can; if it is still inside the block
    `grace` seconds later (stuck in Ray's C++ code), a watching thread prints one line and exits
    with 128 + the signal. The signals reach the thread through `signal.set_wakeup_fd`.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    done = threading.Event()

    def watch() -> None:
        while not done.is_set():
            if not select.select([read_fd], [], [], 0.2)[0]:
                continue
            for signum in os.read(read_fd, 64):
                if signum in (signal.SIGINT, signal.SIGTERM) and not done.wait(grace):
                    name = signal.Signals(signum).name
                    os.write(2, f"evolve: {name}: stopped while {what}\n".encode())
                    os._exit(128 + signum)

    previous = signal.set_wakeup_fd(write_fd)
    watcher = threading.Thread(target=watch, name="evolve-signals", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        done.set()
        watcher.join()
        signal.set_wakeup_fd(previous)
        os.close(read_fd)
        os.close(write_fd)
