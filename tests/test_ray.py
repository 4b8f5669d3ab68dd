"""The Ray backend against a real Ray: a private local one, and a two-node cluster on loopback.

Every Ray process here is started by these tests (the CLI's private Ray, or `ray start --head` and
`ray start --address` for the cluster), lives under one temporary directory, and is stopped by its
own process id. Token authentication is on throughout: the cluster's token is a file that both
`ray start` commands and the driver read through `RAY_AUTH_TOKEN_PATH`, as Ray documents; the
private Ray makes its own (`~/.ray/auth_token` in a temporary HOME).

Ray rewrites 127.0.0.1 into the machine's routable address (ray-project/ray#26293) unless it runs in
its local-only mode (`RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`), where `ray start --address` refuses to
start a worker node. The head node runs in that mode; the worker node runs the same `ray start`
entry point with that one rewrite turned off, so that the whole cluster listens on 127.0.0.1 only,
which the tests check.
"""

import importlib.util
import ipaddress
import os
import secrets
import shutil
import signal
import socket
import socketserver
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from helpers import (
    LONG_RUN,
    SLEEPY_GENERATIONS,
    outcome,
    process_table,
    rows_written,
    sleepy,
    start_cli,
)

if importlib.util.find_spec("ray") is None:  # not imported here: only the runs below use Ray
    pytest.skip("Ray is not installed (pip install '.[ray]')", allow_module_level=True)

pytestmark = pytest.mark.slow  # each test starts a Ray: about a minute in all

TESTS = Path(__file__).parent
TINY = [
    "--env",
    "CartPole-v1",
    "--generations",
    "3",
    "--pop-size",
    "20",
    "--episodes",
    "2",
    "--target",
    "inf",
    "--set",
    "run.eval_every=2",
    "--set",
    "run.eval_episodes=3",
]
# Long enough (a few seconds) for a node to be killed while it runs.
LONGER = [
    "--env",
    "CartPole-v1",
    "--generations",
    "20",
    "--pop-size",
    "200",
    "--episodes",
    "2",
    "--target",
    "inf",
    "--set",
    "run.eval_every=0",
]
# An env that kills or hangs the worker stepping it, once (tests/fake_envs.py).
FAULTY = [
    "--env",
    "fake_envs:Faulty-v0",
    "--generations",
    "3",
    "--pop-size",
    "12",
    "--episodes",
    "2",
    "--set",
    "run.eval_episodes=2",
]
STARTED = "Ray runtime started."
WORKER_NODE = (
    "import ray._private.services as services; "
    "services.resolve_ip_for_localhost = lambda host: host; "
    "from ray.scripts.scripts import main; main()"
)


# -- processes ------------------------------------------------------------------------------


def _ppids():
    """Live processes: pid -> parent pid."""
    return {pid: parent for pid, (parent, state) in process_table().items() if state != "Z"}


def descendants(pid):
    """Live processes below `pid` (not `pid` itself)."""
    table = _ppids()
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, parent in table.items() if parent in frontier} - found
        found |= frontier
    return found


def processes_mentioning(text):
    """Live processes whose command line contains `text`."""
    found = set()
    for pid in _ppids():
        try:
            if text.encode() in Path(f"/proc/{pid}/cmdline").read_bytes():
                found.add(pid)
        except OSError:
            pass
    return found


def listening(pids):
    """The (address, port) of every TCP socket the processes `pids` listen on."""
    inodes = set()
    for pid in pids:
        try:
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                target = os.readlink(fd)
                if target.startswith("socket:["):
                    inodes.add(target[8:-1])
        except OSError:
            continue
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if fields[3] != "0A" or fields[9] not in inodes:  # 0A: LISTEN
                continue
            hex_address, hex_port = fields[1].split(":")
            raw = bytes.fromhex(hex_address)
            words = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
            address = ipaddress.ip_address(words)
            if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped:
                address = address.ipv4_mapped
            found.add((str(address), int(hex_port, 16)))
    return found


def alive(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def stop(proc, grace=5.0):
    """SIGTERM a process (a `ray start --block`, the CLI), its group and everything below it;
    SIGKILL whatever is left after `grace` seconds (a head node's own shutdown takes ~20 s)."""
    members = {proc.pid}
    for signum, wait in ((signal.SIGTERM, grace), (signal.SIGKILL, 10.0)):
        members |= descendants(proc.pid)
        try:
            os.killpg(proc.pid, signum)
        except ProcessLookupError:
            pass
        for pid in members:
            try:
                os.kill(pid, signum)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            members |= descendants(proc.pid)
            proc.poll()
            if not any(alive(pid) for pid in members):
                return
            time.sleep(0.1)
    raise AssertionError(f"still running: {[pid for pid in members if alive(pid)]}")


def assert_none_left(marker, timeout=30.0):
    """No process mentioning `marker` (the tests' Ray directory) is alive (waiting `timeout`)."""
    deadline = time.monotonic() + timeout
    while processes_mentioning(marker):
        if time.monotonic() > deadline:
            left = {
                p: Path(f"/proc/{p}/cmdline").read_bytes()[:80]
                for p in processes_mentioning(marker)
            }
            raise AssertionError(f"Ray processes left running: {left}")
        time.sleep(0.2)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# -- runs -----------------------------------------------------------------------------------


@dataclass
class RayHome:
    """A temporary directory for everything Ray: HOME, the token, Ray's temp dir."""

    base: Path
    token: Path
    env: dict = field(default_factory=dict)

    def cli_env(self, **extra):
        env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
        env.update(self.env, **extra)
        env["PYTHONPATH"] = os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])
        return env


@pytest.fixture(scope="module")
def ray_home():
    base = Path(tempfile.mkdtemp(prefix="evray-", dir="/tmp"))  # short: Unix socket paths
    (base / "home").mkdir()
    (base / "tmp").mkdir()
    token = base / "auth_token"
    token.write_text(secrets.token_hex(32))  # what `ray get-auth-token --generate` writes
    token.chmod(0o600)
    home = RayHome(base, token)
    home.env = {
        "HOME": str(base / "home"),
        "RAY_TMPDIR": str(base / "tmp"),
        "RAY_AUTH_MODE": "token",
        "RAY_USAGE_STATS_ENABLED": "0",
    }
    yield home
    assert_none_left(str(base))
    shutil.rmtree(base, ignore_errors=True)


def evolve(args, cwd, env, timeout=240):
    return subprocess.run(
        [sys.executable, "-m", "evolve", *map(str, args)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The process backend's runs of TINY, LONGER and FAULTY (the fault already spent)."""
    cwd = tmp_path_factory.mktemp("reference")
    marker = cwd / "already-faulted"
    marker.touch()
    faulty = [*FAULTY, "--set", f"env.kwargs.marker='{marker}'"]
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])
    )
    runs = {}
    for name, args in (("tiny", TINY), ("longer", LONGER), ("faulty", faulty)):
        result = evolve(["run", *args, "--workers", "2", "--name", name], cwd, env)
        assert result.returncode == 0, result.stderr
        runs[name] = outcome(cwd / "populations" / name)
    return runs


# -- a private local Ray --------------------------------------------------------------------


def test_private_local_ray_gives_the_process_backend_history(tmp_path, ray_home, reference):
    started = time.monotonic()
    result = evolve(
        ["run", *TINY, "--workers", "2", "--backend", "ray", "--name", "r"],
        tmp_path,
        ray_home.cli_env(),
    )
    assert result.returncode == 0, result.stderr
    run_dir = tmp_path / "populations" / "r"
    assert outcome(run_dir) == reference["tiny"]
    log_text = (run_dir / "run.log").read_text()
    assert "Ray: 2 actors on a private local Ray (127.0.0.1)" in log_text
    assert "RayWorker-" in log_text  # the actors' records reach the run's log
    assert len(result.stdout.strip().splitlines()) == 1, result.stdout  # nothing from Ray
    # Token authentication was on: Ray made the token a private instance uses.
    assert (ray_home.base / "home" / ".ray" / "auth_token").exists()
    assert_none_left(str(ray_home.base / "tmp"))
    print(f"private Ray run: {time.monotonic() - started:.1f} s")


@pytest.mark.parametrize("setting", ["shared", "pairs", "own"])
def test_each_start_setting_gives_on_ray_the_process_backends_history(tmp_path, ray_home, setting):
    """`evaluation.starts`, each setting: the Ray backend plays the seeds the process pool does."""
    args = [*TINY, "--algo", "openai-es", "--set", f"evaluation.starts={setting}", "--workers", 2]
    env = dict(os.environ, PYTHONPATH=str(TESTS))
    pooled = evolve(["run", *args, "--name", "p"], tmp_path, env)
    assert pooled.returncode == 0, pooled.stderr
    on_ray = evolve(["run", *args, "--backend", "ray", "--name", "r"], tmp_path, ray_home.cli_env())
    assert on_ray.returncode == 0, on_ray.stderr
    runs = tmp_path / "populations"
    assert f'starts = "{setting}"' in (runs / "r" / "config.toml").read_text()
    assert outcome(runs / "r") == outcome(runs / "p")


@pytest.mark.parametrize("mode", ["kill", "hang"])
def test_a_ray_worker_that_dies_or_hangs_once_is_replaced_and_results_are_identical(
    tmp_path, ray_home, reference, mode
):
    marker = tmp_path / "faulted"
    result = evolve(
        ["run", *FAULTY, "--workers", "2", "--backend", "ray", "--name", "f"]
        + ["--set", f"env.kwargs.marker='{marker}'", "--set", f"env.kwargs.mode='{mode}'"]
        + ["--set", "evaluation.chunk_timeout=3"],
        tmp_path,
        ray_home.cli_env(),
    )
    assert result.returncode == 0, result.stderr
    assert marker.exists(), "the fault should have happened"
    expected = {"kill": "Ray worker lost", "hang": "3 s deadline (Ray worker killed)"}[mode]
    assert expected in result.stderr and "retrying" in result.stderr, result.stderr
    assert outcome(tmp_path / "populations" / "f") == reference["faulty"]
    assert_none_left(str(ray_home.base / "tmp"))


def holds(pid, path):
    """Whether process `pid` has `path` open."""
    try:
        fds = list(Path(f"/proc/{pid}/fd").iterdir())
    except OSError:
        return False
    return any(os.path.realpath(fd) == str(path.resolve()) for fd in fds)


def test_private_ray_listens_on_loopback_only_and_stops_with_the_run(tmp_path, ray_home):
    proc = start_cli(
        *LONG_RUN,
        *["--workers", "2", "--backend", "ray", "--name", "long"],
        cwd=tmp_path,
        env=ray_home.cli_env(),
        start_new_session=True,
    )
    try:
        history_file = tmp_path / "populations" / "long" / "history.csv"
        deadline = time.monotonic() + 120
        while not history_file.exists() or len(history_file.read_text().splitlines()) < 3:
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "no generation within 120 s"
            time.sleep(0.1)
        ray_pids = descendants(proc.pid)
        assert len(ray_pids) >= 4, "a GCS, a raylet and two actors at least"
        lock = tmp_path / "populations" / "long" / "run.lock"
        assert holds(proc.pid, lock), "the run holds its lock"
        assert not [pid for pid in ray_pids if holds(pid, lock)], "no Ray process holds it"
        sockets = listening(ray_pids | {proc.pid})
        assert sockets, "Ray's servers should be listening"
        assert {address for address, _ in sockets} == {"127.0.0.1"}, sockets
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=60)
        assert proc.returncode == 143, stderr
    finally:
        stop(proc)
    assert_none_left(str(ray_home.base / "tmp"))


def test_ctrl_c_mid_generation_on_ray_stops_at_once_and_resume_is_identical(tmp_path, ray_home):
    marker, run_dir = tmp_path / "slow", tmp_path / "populations" / "z"
    slow = sleepy(marker)
    straight = evolve(["run", *slow, "--workers", "2", "--name", "s"], tmp_path, ray_home.cli_env())
    assert straight.returncode == 0, straight.stderr
    proc = start_cli(
        *["run", *slow, "--workers", "2", "--backend", "ray", "--name", "z"],
        cwd=tmp_path,
        env=ray_home.cli_env(),
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while rows_written(run_dir) < 3:
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "no generation within 120 s"
            time.sleep(0.05)
        marker.touch()  # from now on a generation takes over 20 s
        time.sleep(1.0)
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=30)
        assert proc.returncode == 130 and time.monotonic() - sent < 10, stderr
    finally:
        stop(proc)
    marker.unlink()
    assert rows_written(run_dir) < SLEEPY_GENERATIONS
    resumed = evolve(
        ["resume", "z", "--env-module", "fake_envs", "--backend", "ray", "--workers", "2"],
        tmp_path,
        ray_home.cli_env(),
    )
    assert resumed.returncode == 0, resumed.stderr
    assert outcome(run_dir) == outcome(tmp_path / "populations" / "s")
    assert_none_left(str(ray_home.base / "tmp"))


class _GrpcLookalike(socketserver.BaseRequestHandler):
    """Answers HTTP/2's preface as a gRPC server does, then nothing: Ray's client waits."""

    def handle(self):
        self.request.recv(64)
        self.request.sendall(bytes([0, 0, 0, 4, 0, 0, 0, 0, 0]))  # an empty SETTINGS frame
        time.sleep(120)


def test_ctrl_c_works_while_ray_init_hangs(tmp_path, ray_home):
    server = socketserver.ThreadingTCPServer(("127.0.0.1", 0), _GrpcLookalike)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    address = f"127.0.0.1:{server.server_address[1]}"
    env = ray_home.cli_env(RAY_AUTH_TOKEN_PATH=str(ray_home.token))
    proc = start_cli(
        *["run", *TINY, "--backend", "ray", "--ray-address", address, "--name", "h"],
        cwd=tmp_path,
        env=env,
        start_new_session=True,
    )
    try:
        time.sleep(8)  # Ray is importing, then waiting for the lookalike's answers
        assert proc.poll() is None, proc.communicate()[1]
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=30)
    finally:
        stop(proc)
        server.shutdown()
    assert proc.returncode == 130, stderr
    assert "evolve: SIGINT: stopped while Ray was starting" in stderr
    assert time.monotonic() - sent < 15


def test_sigterm_while_a_private_ray_starts_is_exit_143_with_a_checkpoint(tmp_path, ray_home):
    proc = start_cli(
        *["run", *TINY, "--backend", "ray", "--name", "t"],
        cwd=tmp_path,
        env=ray_home.cli_env(),
        start_new_session=True,
    )
    run_log = tmp_path / "populations" / "t" / "run.log"
    try:
        deadline = time.monotonic() + 60
        while not run_log.exists():  # the run directory is made: Ray starts next
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[1]
            time.sleep(0.01)
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 143, stderr
    assert "checkpoint written; continue with: evolve resume t" in stderr
    resumed = evolve(["resume", "t", "--workers", "2"], tmp_path, ray_home.cli_env())
    assert resumed.returncode == 0, resumed.stderr
    assert_none_left(str(ray_home.base / "tmp"))


# -- a two-node cluster on loopback ---------------------------------------------------------


@dataclass
class Cluster:
    """`ray start --head` plus worker nodes, each a `ray start --block` process group."""

    home: RayHome
    port: int
    nodes: list = field(default_factory=list)

    @property
    def address(self):
        return f"127.0.0.1:{self.port}"

    def env(self, **extra):
        return self.home.cli_env(**{"RAY_AUTH_TOKEN_PATH": str(self.home.token), **extra})

    def start(self, args, env, name):
        out = self.home.base / f"{name}.out"
        proc = subprocess.Popen(
            args,
            env=env,
            stdout=out.open("w"),
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its own process group, stopped by its id
        )
        self.nodes.append(proc)
        deadline = time.monotonic() + 120
        while STARTED not in out.read_text():
            assert proc.poll() is None, f"{name} exited: {out.read_text()[-2000:]}"
            assert time.monotonic() < deadline, f"{name} not up in 120 s: {out.read_text()[-2000:]}"
            time.sleep(0.2)
        return proc

    def start_head(self):
        ray = [sys.executable, "-m", "ray.scripts.scripts"]
        return self.start(
            ray
            + ["start", "--head", f"--port={self.port}", "--node-ip-address=127.0.0.1"]
            + ["--num-cpus=1", "--include-dashboard=false", "--disable-usage-stats", "--block"]
            + [f"--dashboard-agent-listen-port={free_port()}", f"--temp-dir={self.home.base}/c"],
            self.env(RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0"),
            "head",
        )

    def start_worker(self, name):
        return self.start(
            [sys.executable, "-c", WORKER_NODE, "start", f"--address={self.address}"]
            + ["--num-cpus=1", "--disable-usage-stats", "--block"]
            + [f"--dashboard-agent-listen-port={free_port()}"],
            self.env(),
            name,
        )

    def pids(self):
        return {pid for node in self.nodes for pid in descendants(node.pid) | {node.pid}}


@pytest.fixture(scope="module")
def cluster(ray_home):
    started = time.monotonic()
    c = Cluster(ray_home, free_port())
    try:
        c.start_head()
        c.start_worker("worker")
        print(f"two-node cluster up in {time.monotonic() - started:.1f} s")
        yield c
    finally:
        for node in reversed(c.nodes):
            stop(node)
        assert_none_left(str(ray_home.base / "c"))


def test_two_node_cluster_on_loopback_gives_the_process_backend_history(
    tmp_path, cluster, reference
):
    sockets = listening(cluster.pids())
    assert sockets and {address for address, _ in sockets} == {"127.0.0.1"}, sockets
    result = evolve(
        ["run", *TINY, "--backend", "ray", "--ray-address", cluster.address, "--name", "c"],
        tmp_path,
        cluster.env(),
    )
    assert result.returncode == 0, result.stderr
    run_dir = tmp_path / "populations" / "c"
    assert outcome(run_dir) == reference["tiny"]
    log_text = (run_dir / "run.log").read_text()
    assert f"Ray: 2 actors on {cluster.address}" in log_text
    nodes = {word.split("-")[1] for word in log_text.split() if word.startswith("RayWorker-")}
    assert len(nodes) == 2, f"chunks should have run on both nodes, ran on {nodes}"


def test_a_driver_without_the_cluster_token_is_refused(tmp_path, cluster):
    wrong = tmp_path / "wrong_token"
    wrong.write_text(secrets.token_hex(32))
    result = evolve(
        ["run", *TINY, "--backend", "ray", "--ray-address", cluster.address, "--name", "w"],
        tmp_path,
        cluster.env(RAY_AUTH_TOKEN_PATH=str(wrong)),
        timeout=120,
    )
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr, result.stderr
    # Ray's C++ client may print its own warning first; evolve's error is the last line.
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("evolve: error: evaluation.ray_address"), result.stderr
    assert "InvalidAuthToken" in last, last


def test_a_worker_node_killed_mid_run_costs_a_retry_and_the_history_is_identical(
    tmp_path, cluster, reference
):
    node = cluster.start_worker("doomed")  # a third node, just for this test
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "evolve", "run", *LONGER, "--backend", "ray"]
            + ["--ray-address", cluster.address, "--name", "k"],
            cwd=tmp_path,
            env=cluster.env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        history_file = tmp_path / "populations" / "k" / "history.csv"
        deadline = time.monotonic() + 120
        while not history_file.exists() or len(history_file.read_text().splitlines()) < 3:
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "no generation within 120 s"
            time.sleep(0.05)
        raylet = sorted(descendants(node.pid) & processes_mentioning("raylet/raylet"))
        assert len(raylet) == 1, "the node's raylet"
        killed = descendants(raylet[0]) | set(raylet)  # the raylet and its workers (the actor)
        for pid in killed:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:  # gone with the raylet already
                pass
        killed_at = time.monotonic()
        stdout, stderr = proc.communicate(timeout=180)
        assert proc.returncode == 0, stderr
        assert "Ray worker lost" in stderr and "retrying" in stderr, stderr
        assert outcome(tmp_path / "populations" / "k") == reference["longer"]
        retried = [line for line in stderr.splitlines() if "retrying" in line]
        print(f"the run ended {time.monotonic() - killed_at:.1f} s after the node was killed;")
        print("\n".join(retried))
    finally:
        if proc.poll() is None:
            proc.kill()
        stop(node)
