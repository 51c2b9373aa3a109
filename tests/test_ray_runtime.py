"""``agents.ray_runtime``: the embedded Ray listens on loopback only, tasks' results and errors,
an unreachable cluster fails fast, and no Ray process outlives its driver (SIGTERM, kill -9).

The tests without a Ray in this process come first; then one embedded Ray for the rest of the
module, started after a ``kill -9``ed driver left its Ray behind.
"""

from __future__ import annotations

import contextlib
import ipaddress
import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from agents import ray_runtime
from agents.ray_runtime import init_ray, run_tasks

pytestmark = pytest.mark.xdist_group("ray")  # starts an embedded Ray (tests/conftest.py)

ray = pytest.importorskip("ray")
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # Ray's workers cannot import this test file
REPO = Path(__file__).resolve().parents[1]


def _parse(text: str) -> int:
    return int(text)


def _die() -> None:
    os._exit(3)  # the worker dies (as in a crash or out of memory)


def _stat(pid: int) -> list[str] | None:
    """Fields 3.. of ``/proc/PID/stat`` (state, ppid, ...), None when the process is gone or a zombie."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return None if fields[0] in ("Z", "X") else fields


def _tree(root: int) -> dict[int, str]:
    """``root`` and every process descending from it, each with its start time."""
    stats = {int(p.name): _stat(int(p.name)) for p in Path("/proc").glob("[0-9]*")}
    children: dict[int, list[int]] = {}
    for pid, fields in stats.items():
        if fields is not None:
            children.setdefault(int(fields[1]), []).append(pid)
    found, todo = {}, [root]
    while todo:
        pid = todo.pop()
        if stats.get(pid) is not None:
            found[pid] = stats[pid][19]
            todo += children.get(pid, [])
    return found


def _alive(procs: dict[int, str]) -> list[int]:
    """The processes of ``procs`` (pid -> start time) still running."""
    return [pid for pid, start in procs.items() if (fields := _stat(pid)) and fields[19] == start]


def _listening(pids) -> list[tuple[int, str, str, int]]:
    """Every listening TCP socket of ``pids``: (pid, process name, address, port), from ``/proc``."""
    sockets = {}
    for table in ("tcp", "tcp6"):
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == "0A":  # LISTEN
                hex_ip, hex_port = fields[1].split(":")
                raw = bytes.fromhex(hex_ip)
                raw = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))  # each 32-bit word is host order
                sockets[f"socket:[{fields[9]}]"] = (str(ipaddress.ip_address(raw)), int(hex_port, 16))
    found = []
    for pid in pids:
        try:
            name = Path(Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0].decode()).name
            fds = list(Path(f"/proc/{pid}/fd").iterdir())
        except OSError:
            continue
        for fd in fds:
            with contextlib.suppress(OSError):  # e.g. the one that listed the folder, closed since
                if (link := os.readlink(fd)) in sockets:
                    found.append((pid, name, *sockets[link]))
    return found


def _loopback(address: str) -> bool:
    ip = ipaddress.ip_address(address)
    return ip.is_loopback or (ip.version == 6 and ip.ipv4_mapped is not None and ip.ipv4_mapped.is_loopback)


def _driver(code: str) -> subprocess.Popen:
    """A Python process running ``code`` in this checkout, as a sweep's driver."""
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)], cwd=REPO, stdout=subprocess.PIPE, text=True)


def _wait_for(condition, seconds: float = 30.0) -> None:
    deadline = time.monotonic() + seconds
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.2)


def test_unreachable_address_fails_fast_in_one_line():
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    with pytest.raises(ValueError, match=f"cannot reach a Ray cluster at 127.0.0.1:{port}") as info:
        init_ray(f"127.0.0.1:{port}")
    assert time.monotonic() - t0 < 30
    assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match="HOST:PORT"):
        init_ray("head-without-port")


def _serve_once(reply: bytes | None) -> int:
    """A port where a server accepts one connection and sends ``reply`` (None: stays silent)."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()

    def serve() -> None:
        conn, _ = server.accept()
        conn.recv(64)
        if reply is not None:
            conn.sendall(reply)
            conn.close()
        else:
            time.sleep(5)

    threading.Thread(target=serve, daemon=True).start()
    return server.getsockname()[1]


@pytest.mark.parametrize(
    ("reply", "why"),
    [
        (None, "no HTTP/2 answer within 1 s"),
        (b"HTTP/1.1 400 Bad Request\r\n\r\n", "not an HTTP/2 SETTINGS frame"),
        (b"", "not an HTTP/2 SETTINGS frame"),  # closes at once
    ],
)
def test_an_address_where_another_server_listens_fails_fast_in_one_line(monkeypatch, reply, why):
    monkeypatch.setattr(ray_runtime, "_CONNECT_TIMEOUT_S", 1.0)
    port = _serve_once(reply)
    t0 = time.monotonic()
    with pytest.raises(ValueError, match=f"127.0.0.1:{port} answers, but not as a Ray cluster") as info:
        init_ray(f"127.0.0.1:{port}")
    assert why in str(info.value) and "\n" not in str(info.value) and time.monotonic() - t0 < 5
    assert not ray.is_initialized()


def test_sigterm_stops_the_drivers_ray(tmp_path):
    started = tmp_path / "started"
    driver = _driver(
        f"""
        import time
        from pathlib import Path
        from agents.ray_runtime import run_tasks

        def nap(path):
            Path(path).write_text("")
            time.sleep(60)

        for _ in run_tasks(nap, [({str(started)!r},)], workers=1):
            pass
        """
    )
    try:
        _wait_for(started.exists)
        procs = {pid: start for pid, start in _tree(driver.pid).items() if pid != driver.pid}
        assert len(procs) >= 3  # GCS, raylet, the task's worker, ...
        driver.send_signal(signal.SIGTERM)
        assert driver.wait(timeout=30) in (1, 128 + signal.SIGTERM)  # inside ray.wait, Ray makes it SystemExit(1)
        _wait_for(lambda: not _alive(procs), seconds=5)
        assert not (ray_runtime._root() / str(driver.pid)).exists()
    finally:
        driver.kill()


@pytest.fixture(scope="module")
def embedded():
    """The processes a ``kill -9``ed driver's Ray left running, then this process's own embedded Ray."""
    driver = _driver(
        """
        import os, time
        import ray
        from agents.ray_runtime import init_ray

        def pid():
            return os.getpid()

        init_ray(None, workers=1)
        ray.get(ray.remote(num_cpus=1)(pid).remote())  # a worker too
        print("ready", flush=True)
        time.sleep(120)
        """
    )
    assert driver.stdout.readline().strip() == "ready"
    orphans = {pid: start for pid, start in _tree(driver.pid).items() if pid != driver.pid}
    driver.kill()
    driver.wait()
    assert init_ray(None, workers=1)
    yield orphans
    ray_runtime._stop_local()


def test_embedded_ray_listens_on_loopback_only(embedded):
    assert ray.get(ray.remote(num_cpus=1)(_parse).remote("7")) == 7  # a worker is up too
    sockets = _listening(_tree(os.getpid()))
    names = {name for _, name, _, _ in sockets}
    assert {"gcs_server", "raylet", "ray::RuntimeEnvAgent"} <= names, sockets  # the agent was on the outside address
    assert any(pid == os.getpid() for pid, _, _, _ in sockets), sockets  # the driver
    assert any(name == "ray::IDLE" for name in names), sockets  # the worker
    assert all(_loopback(address) for _, _, address, _ in sockets), sockets


def test_a_real_gcs_passes_the_address_check(embedded):
    ray_runtime._check_reachable(ray.get_runtime_context().gcs_address)  # raises if the probe misreads Ray


def test_killed_drivers_ray_processes_are_gone(embedded):
    assert embedded  # the Ray of the killed driver had processes of its own
    assert _alive(embedded) == []


def test_run_tasks_yields_results_and_error_lines(embedded):
    got = sorted(run_tasks(_parse, [("1",), ("x",), ("3",)]))
    assert got == [(0, 1, None), (1, None, "ValueError: invalid literal for int() with base 10: 'x'"), (2, 3, None)]
    [(i, result, error)] = run_tasks(_die, [()])
    assert (i, result) == (0, None) and error.startswith("WorkerCrashedError: "), error
    assert ray.is_initialized()  # run_tasks leaves a Ray it did not start running
    assert list(run_tasks(_parse, [])) == []
