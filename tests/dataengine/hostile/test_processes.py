"""Hostile process events: the build or the inspect server's parent killed or signalled alone.

Each test runs the real CLI in its own session (so a failure can clean up the whole group) and
records every descendant before the signal, so a leftover worker, forkserver, resource tracker or
rerun server is seen even after it was re-parented to init.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from tests.conftest import tiny_recipe, write_recipe

GONE_WITHIN_S = 10.0


def _cli(*args, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "dataengine.cli", *map(str, args)],
                            start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def _wait_for(predicate, proc: subprocess.Popen, timeout: float = 20.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        if proc.poll() is not None:
            pytest.fail(f"exited early with {proc.returncode}: {proc.stderr.read()}")
        time.sleep(0.02)
    pytest.fail(f"condition not reached in {timeout} s")


def _descendants(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _alive(procs: list[psutil.Process]) -> list[psutil.Process]:
    alive = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                alive.append(p)
        except psutil.NoSuchProcess:
            pass
    return alive


def _assert_all_gone(procs: list[psutil.Process], proc: subprocess.Popen) -> None:
    """Every recorded descendant has exited within GONE_WITHIN_S; kill leftovers either way."""
    deadline = time.monotonic() + GONE_WITHIN_S
    while _alive(procs) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = [(p.pid, " ".join(p.cmdline())[:90]) for p in _alive(procs)]
    for p in _alive(procs):
        p.kill()
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    assert not left, f"still running {GONE_WITHIN_S} s after the signal: {left}"


# -- dataengine build ----------------------------------------------------------------------------

def _slow_recipe(tmp_path: Path) -> Path:
    """Enough 1-episode tasks for 2 workers that the build is mid-way for a few seconds."""
    recipe = tiny_recipe(sources=[{"name": "proc", "type": "procedural", "episodes": 24,
                                   "params": {"frames": 12, "height": 96, "width": 128}}],
                         shards={"max_samples": 3, "episodes_per_task": 1},
                         splits={"train": 1.0}, executor={"workers": 2})
    return write_recipe(tmp_path / "r.yaml", recipe)


def _worker_started(build_pid: int) -> bool:
    # Workers are forked by the forkserver: a descendant whose parent is not the build itself.
    return any(p.ppid() != build_pid for p in _descendants(build_pid))


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_build_main_pid_killed_leaves_no_process_and_resumes(tmp_path, sig):
    recipe, out = _slow_recipe(tmp_path), tmp_path / "ds"
    proc = _cli("build", recipe, "--out", out, "--quiet")
    _wait_for(lambda: _worker_started(proc.pid), proc)
    time.sleep(0.3)  # let the workers get into their first tasks
    procs = _descendants(proc.pid)
    assert len(procs) >= 3  # resource tracker, forkserver, >= 1 worker
    os.kill(proc.pid, sig)  # the main pid only, not the group
    try:
        rc = proc.wait(timeout=GONE_WITHIN_S)
    finally:
        _assert_all_gone(procs, proc)
    assert not (out / "manifest.json").exists(), "the build finished before the signal"
    if sig == signal.SIGTERM:
        assert rc == 128 + signal.SIGTERM
        assert "error: build stopped by SIGTERM" in proc.stderr.read()
    resumed = _cli("build", recipe, "--out", out, "--quiet")
    assert resumed.wait(timeout=60) == 0, resumed.stderr.read()
    verified = _cli("verify", out, "--quiet")
    assert verified.wait(timeout=60) == 0, verified.stdout.read()


# -- dataengine inspect --serve ------------------------------------------------------------------

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stranger() -> socket.socket:
    """Another program's listener on 127.0.0.1 (an ephemeral port)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(8)
    s.settimeout(0.5)
    return s


def _received(stranger: socket.socket) -> bytes:
    """Bytes sent to the stranger by anyone who connected (a bare connect is allowed)."""
    got = b""
    while True:
        try:
            conn, _ = stranger.accept()
        except TimeoutError:
            return got
        with conn:
            conn.settimeout(0.5)
            try:
                while chunk := conn.recv(65536):
                    got += chunk
            except TimeoutError:
                pass


def test_inspect_serve_on_a_taken_port_is_an_error_and_sends_nothing(built_dataset):
    with _stranger() as stranger:
        port = stranger.getsockname()[1]
        proc = _cli("inspect", built_dataset, "--samples", 1, "--serve", "--port", port)
        try:
            _, err = proc.communicate(timeout=20)  # streaming to the stranger would block here
        finally:
            os.killpg(proc.pid, signal.SIGKILL) if proc.poll() is None else None
        assert proc.returncode in (1, 2), err
        assert f"error: inspect: port {port}" in err
        assert _received(stranger) == b""


def test_serve_sends_nothing_when_the_port_is_taken_after_the_free_check(monkeypatch):
    """The race the free-port check cannot close: the recording goes only to the server whose
    own process holds the listening socket."""
    from dataengine.errors import InputError
    from dataengine.inspect import sinks

    monkeypatch.setattr(sinks, "_check_port_free", lambda port: None, raising=False)
    with _stranger() as stranger:
        port = stranger.getsockname()[1]
        with pytest.raises(InputError, match=f"listening on 127.0.0.1:{port}"):
            out = sinks.open_recording("hostile", serve=True, port=port)
            out.rec.log("x", __import__("rerun").TextDocument("secret"))
            out.rec.flush(timeout_sec=2)  # (close() would wait forever on a stranger)
        assert _received(stranger) == b""


def _server_listening(parent_pid: int, port: int) -> list[psutil.Process]:
    for p in _descendants(parent_pid):
        try:
            if any(c.status == psutil.CONN_LISTEN and c.laddr.port == port
                   for c in p.net_connections(kind="tcp")):
                assert all(c.laddr.ip == "127.0.0.1" for c in p.net_connections(kind="tcp")
                           if c.status == psutil.CONN_LISTEN)
                return _descendants(parent_pid)
        except psutil.NoSuchProcess:
            pass
    return []


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL],
                         ids=["SIGTERM", "SIGINT", "SIGKILL"])
def test_inspect_serve_child_stops_when_the_parent_is_signalled(built_dataset, sig):
    port = _free_port()
    proc = _cli("inspect", built_dataset, "--samples", 1, "--serve", "--port", port)
    procs = _wait_for(lambda: _server_listening(proc.pid, port), proc)
    os.kill(proc.pid, sig)  # the parent only, as `kill PID` or a supervisor would
    try:
        rc = proc.wait(timeout=GONE_WITHIN_S)
    finally:
        _assert_all_gone(procs, proc)
    if sig == signal.SIGTERM:
        assert rc == 128 + signal.SIGTERM
