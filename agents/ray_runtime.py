"""Start, attach to and stop Ray safely, and run tasks on it (sweeps and ``shepherd-phys reproduce``).

Ray's servers have no authentication by default: whoever reaches one of their ports runs code as
this user. So the embedded Ray (no address) runs in Ray's single-node mode (the one it uses on
macOS and Windows) on 127.0.0.1, where every server it starts (GCS, raylet and object manager,
driver and workers, runtime-env and dashboard agents, metrics) listens on loopback only, with the
dashboard off; a start that does not end up on 127.0.0.1 is shut down and refused.

Its sessions live in a folder of its own, ``<tmp>/shepherd-ray-<uid>/<driver pid>/`` (``<tmp>`` is
``RAY_TMPDIR`` or ``/tmp``), holding ``driver.json``: the driver's pid and start time. Every process of
a Ray session keeps its log files open in its session folder, so the processes holding a file in a
folder are exactly that embedded Ray's, and never those of a Ray the user started. The driver shuts
its Ray down on normal exit, Ctrl-C, SIGTERM and when ``run_tasks`` is closed, then kills any of
those processes still running and deletes the folder; the next start does the same for the folders
whose driver is gone (a ``kill -9``: Ray's agents outlive their driver, one of them listening).
Finding those processes reads ``/proc`` (Linux; elsewhere a dead driver's leftovers stay).

A cluster (``HOST:PORT``) is first tried with a TCP connect and the opening of an HTTP/2 (gRPC)
connection, as Ray itself retries an unreachable address, or one where some other server listens,
for minutes; this checkout's ``shepherd_phys`` and ``agents`` go to its workers.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import os
import shutil
import signal
import socket
import stat
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import ray
from ray._private import ray_constants

import agents
import shepherd_phys
from shepherd_phys.fileio import read_json, write_json_atomic

_LOOPBACK = "127.0.0.1"
_CONNECT_TIMEOUT_S = 10.0
"""How long the TCP check of a cluster address waits (a host that drops the connect)."""
_DRIVER_FILE = "driver.json"

_folder: Path | None = None
"""The folder of the embedded Ray this process started and has not stopped yet."""


def init_ray(address: str | None, workers: int | None = None) -> bool:
    """Start an embedded loopback-only Ray (address None; `workers` CPUs, default os.cpu_count()) or attach to a cluster; True when this call started it."""
    if ray.is_initialized():
        return False
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if address is None:
        _start_local(workers or os.cpu_count() or 1)
    else:
        _check_reachable(address)
        ray.init(
            address=address,
            logging_level=logging.ERROR,
            log_to_driver=False,
            runtime_env={"py_modules": [shepherd_phys, agents]},  # the cluster's nodes need the dependencies
        )
    return True


def run_tasks(
    fn: Callable[..., Any], calls: Sequence[tuple[Any, ...]], address: str | None = None, workers: int | None = None
) -> Iterator[tuple[int, Any, str | None]]:
    """Run fn(*calls[i]) as Ray tasks (one CPU each, no retries); yield (i, result, None) as each finishes,
    or (i, None, "ExcType: first line") when the task raised or its worker died. Shuts down a Ray it started
    (also on Ctrl-C / SIGTERM / generator close)."""
    if not calls:
        return
    main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGTERM) if main else None
    started = False
    try:
        started = init_ray(address, workers)
        if main:  # after ray.init, which installs a handler of its own
            signal.signal(signal.SIGTERM, _exit_on_sigterm)
        task = ray.remote(num_cpus=1, max_retries=0)(fn)
        pending = {task.remote(*args): i for i, args in enumerate(calls)}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            i = pending.pop(done[0])
            try:
                result, error = ray.get(done[0]), None
            except ray.exceptions.RayError as exc:  # the task raised, or its worker died (crash, out of memory)
                cause = exc.cause if isinstance(exc, ray.exceptions.RayTaskError) and exc.cause else exc
                result, error = None, f"{type(cause).__name__}: {(str(cause).splitlines() or [''])[0]}"
            yield i, result, error
    finally:
        if started and address is None:
            _stop_local()
        elif started:
            ray.shutdown()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _stop_local() -> None:
    """Shut down the embedded Ray this process started, kill any of its processes still running and
    delete its folder (also at exit); nothing when there is none."""
    global _folder
    if _folder is None:
        return
    folder, _folder = _folder, None
    ray.shutdown()
    _kill_and_remove(folder)


atexit.register(_stop_local)


def _exit_on_sigterm(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)  # as Ctrl-C raises KeyboardInterrupt: every `finally` runs


def _start_local(cpus: int) -> None:
    """``ray.init`` of a new single-node Ray on 127.0.0.1 in this driver's folder, after clearing dead ones'."""
    global _folder

    root = _root()
    _clean_leftovers(root)
    folder = root / str(os.getpid())
    folder.mkdir(exist_ok=True)
    write_json_atomic(folder / _DRIVER_FILE, {"pid": os.getpid(), "start": _start_time(os.getpid())})
    _folder = folder
    # Ray turns a node address of 127.0.0.1 into this machine's outside address, whose servers then
    # listen on all interfaces, unless it runs as one node (ENABLE_RAY_CLUSTER False: what Ray reads
    # RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER into, at import). Set for this ray.init only: the processes
    # it starts get 127.0.0.1 on their command lines.
    cluster_mode = ray_constants.ENABLE_RAY_CLUSTER
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        ray.init(
            address="local",  # a new Ray of our own even when `ray start` left a cluster running
            num_cpus=cpus,
            include_dashboard=False,
            _node_ip_address=_LOOPBACK,
            _temp_dir=str(folder),
            logging_level=logging.ERROR,
            log_to_driver=False,
        )
        if ray.util.get_node_ip_address() != _LOOPBACK:
            raise RuntimeError(f"the embedded Ray runs on {ray.util.get_node_ip_address()}, not {_LOOPBACK}; refused")
    except BaseException:
        _stop_local()
        raise
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = cluster_mode


def _check_reachable(address: str) -> None:
    """``ValueError``, within about twice ``_CONNECT_TIMEOUT_S``, when nothing accepts a TCP connection at
    ``[ray://]HOST:PORT`` or what does is no gRPC server (Ray's GCS and client server are; anything else
    would leave ``ray.init`` retrying for minutes)."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ValueError(f"a Ray address is HOST:PORT (e.g. 10.0.0.5:6379), got {address!r}")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=_CONNECT_TIMEOUT_S) as conn:
            answer = _http2_answer(conn)
    except OSError as exc:
        reason = exc.strerror or str(exc) or type(exc).__name__
        raise ValueError(
            f"cannot reach a Ray cluster at {address} ({reason}); is `ray start --head` running there?"
        ) from None
    if answer is not None:
        raise ValueError(f"{address} answers, but not as a Ray cluster ({answer}); is this Ray's GCS port?")


_HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes.fromhex("000000040000000000")
"""HTTP/2's client connection preface and an empty SETTINGS frame (RFC 9113, 3.4): what a gRPC client sends first."""


def _http2_answer(conn: socket.socket) -> str | None:
    """None if the server on ``conn`` answers the HTTP/2 preface with a SETTINGS frame, as every gRPC server
    does at once; else what it did instead."""
    conn.sendall(_HTTP2_PREFACE)
    head = b""
    try:
        while len(head) < 9:
            chunk = conn.recv(9 - len(head))
            if not chunk:
                break
            head += chunk
    except TimeoutError:
        return f"no HTTP/2 answer within {_CONNECT_TIMEOUT_S:g} s"
    if len(head) == 9 and head[3] == 0x04:  # frame type SETTINGS
        return None
    return f"its first bytes {head[:9]!r} are not an HTTP/2 SETTINGS frame"


def _root() -> Path:
    """This user's folder of embedded Rays (made if need be; refused when another user owns it)."""
    root = Path(os.environ.get("RAY_TMPDIR") or "/tmp") / f"shepherd-ray-{os.getuid()}"
    root.mkdir(mode=0o700, parents=True, exist_ok=True)
    info = root.lstat()
    if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid():  # e.g. made by another user of a shared /tmp
        raise PermissionError(f"{root}: not a folder of this user; remove it or set RAY_TMPDIR")
    return root


def _clean_leftovers(root: Path) -> None:
    """Kill the processes of every embedded Ray in ``root`` whose driver is gone, and delete its folder."""
    for folder in root.iterdir():
        if folder.is_dir() and not folder.is_symlink() and not _driver_alive(folder):
            _kill_and_remove(folder)


def _driver_alive(folder: Path) -> bool:
    try:
        driver = read_json(folder / _DRIVER_FILE)
        pid, start = int(driver["pid"]), driver["start"]
    except (OSError, ValueError, KeyError, TypeError):  # a driver still starting, or killed before writing it
        return folder.name.isdigit() and _start_time(int(folder.name)) is not None
    return _start_time(pid) == start


def _start_time(pid: int) -> str | None:
    """When process ``pid`` started (clock ticks since boot; with the pid it names one process even
    after the pid is reused), or None when it is gone or a zombie. On systems without ``/proc``, None."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return None if fields[0] in ("Z", "X") else fields[19]


def _kill_and_remove(folder: Path) -> None:
    """SIGKILL every other process with a file open under ``folder``, then delete it."""
    prefix = f"{folder.resolve()}{os.sep}"
    for proc in Path("/proc").glob("[0-9]*"):
        if int(proc.name) != os.getpid() and any(path.startswith(prefix) for path in _open_files(proc)):
            with contextlib.suppress(OSError):
                os.kill(int(proc.name), signal.SIGKILL)
    shutil.rmtree(folder, ignore_errors=True)


def _open_files(proc: Path) -> Iterator[str]:
    """The paths of the files process ``/proc/PID`` has open (none when it is not ours or gone)."""
    try:
        fds = list((proc / "fd").iterdir())
    except OSError:
        return
    for fd in fds:
        with contextlib.suppress(OSError):
            yield os.readlink(fd)
