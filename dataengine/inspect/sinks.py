"""Where a recording goes: a .rrd file, a spawned viewer, or a local gRPC server.

`--spawn` and `--serve` start the rerun CLI that ships with rerun-sdk bound to 127.0.0.1 and
connect the SDK to it: the SDK's own `serve_grpc`/`spawn` listen on 0.0.0.0, which would expose
the data to the network.

The recording is sent only to a server this process started: the port must be free before the
server starts, and the SDK connects only once the server's own process holds the listening socket
(a stranger already on the port gets nothing). The --serve server never outlives this process: it
is stopped by `Recording.close()`, by SIGTERM or SIGINT to this process, at interpreter exit, and
(Linux, started from the main thread) by the kernel when this process dies.
"""

from __future__ import annotations

import atexit
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import rerun as rr

from ..errors import InputError
from ..shards import temp_name

LOCALHOST = "127.0.0.1"
START_TIMEOUT_S = 20.0


@dataclass
class Recording:
    rec: rr.RecordingStream
    server: subprocess.Popen | None = None   # the --serve server, kept alive until close()
    notes: list[str] = field(default_factory=list)
    guard: ServerGuard | None = None
    save: tuple[Path, Path] | None = None    # (temporary, final) name of the --save file

    def close(self, wait: bool = False) -> None:
        """Flush everything; with a --serve server, wait (for Ctrl+C) when asked, then stop it.
        The --save file gets its final name only here, complete."""
        try:
            self.rec.flush()
            if self.server is not None and wait:
                try:
                    self.server.wait()
                except KeyboardInterrupt:
                    pass
            self.rec.disconnect()
            if self.save is not None:
                os.replace(*self.save)
                self.save = None
        finally:
            self.abort()

    def abort(self) -> None:
        """After a failure: no partial recording under the --save name; the server stopped."""
        try:
            if self.save is not None:
                self.rec.disconnect()
                self.save[0].unlink(missing_ok=True)
                self.save = None
        finally:
            if self.guard is not None:
                self.guard.stop()


class ServerGuard:
    """Stops a server child (its whole process group) exactly once, whatever ends this process
    first: close(), SIGTERM/SIGINT (handlers set while the server runs), or interpreter exit."""

    def __init__(self, proc: subprocess.Popen):
        self.proc, self._previous = proc, {}
        atexit.register(self.stop)
        if threading.current_thread() is threading.main_thread():  # else signal.signal raises
            for sig in (signal.SIGTERM, signal.SIGINT):
                self._previous[sig] = signal.signal(sig, self._on_signal)

    def _on_signal(self, signum, frame):
        self.stop()
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SystemExit(128 + signum)

    def stop(self) -> None:
        if self._previous and threading.current_thread() is threading.main_thread():
            for sig, handler in self._previous.items():
                signal.signal(sig, handler)
            self._previous = {}
        atexit.unregister(self.stop)
        _stop_process_group(self.proc)


def _stop_process_group(proc: subprocess.Popen) -> None:
    if proc.poll() is not None:
        return
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)  # the server runs in its own session: group id = its pid
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=5)
            return
        except subprocess.TimeoutExpired:
            continue


def open_recording(app_id: str, save: str | Path | None = None, spawn: bool = False,
                   serve: bool = False, port: int = 9876) -> Recording:
    """A RecordingStream with the asked-for sinks (a file and/or one viewer connection)."""
    if spawn and serve:
        raise InputError("inspect: choose one of --spawn and --serve")
    if not (save or spawn or serve):
        raise InputError("inspect: say where the recording goes: --save OUT.rrd, --spawn or --serve")
    rec = rr.RecordingStream(app_id)
    sinks, out = [], Recording(rec)
    if save:
        final = Path(save)
        final.parent.mkdir(parents=True, exist_ok=True)
        out.save = (temp_name(final), final)   # renamed by close(): never a partial OUT.rrd
        sinks.append(rr.FileSink(str(out.save[0])))
        out.notes.append(f"saved {save}")
    if spawn or serve:
        args = ["--serve-grpc"] if serve else []
        proc, guard = _start_cli(args + ["--bind", LOCALHOST, "--port", str(port)], port,
                                 detach=spawn)
        url = f"rerun+http://{LOCALHOST}:{port}/proxy"
        sinks.append(rr.GrpcSink(url))
        if serve:
            out.server, out.guard = proc, guard
        out.notes.append(f"serving {url} (open it with: rerun {url}); Ctrl+C stops" if serve
                         else f"viewer on {url}")
    rec.set_sinks(*sinks)
    return out


def _start_cli(args: list[str], port: int,
               detach: bool) -> tuple[subprocess.Popen, ServerGuard | None]:
    """Start the rerun CLI and return once it listens on LOCALHOST:port itself. A server (not
    detached) is guarded from the moment it exists: a signal while it starts stops it too."""
    _check_port_free(port)
    cmd = _rerun_command() + args
    # Always its own session: Ctrl+C reaches this process only, which then stops the server's
    # group; a --spawn viewer is detached and meant to outlive us.
    launch = cmd if detach else _die_with_parent(cmd)
    proc = subprocess.Popen(launch, start_new_session=True, stdout=subprocess.DEVNULL)
    guard = None if detach else ServerGuard(proc)
    try:
        _wait_until_listening(proc, port, cmd)
    except BaseException:
        guard.stop() if guard is not None else _stop_process_group(proc)
        raise
    return proc, guard


def _check_port_free(port: int) -> None:
    if not 0 < port < 65536:
        raise InputError(f"inspect: --port {port}: not a TCP port (1-65535)")
    with socket.socket() as s:
        # SO_REUSEADDR: an old connection in TIME_WAIT is no conflict, a listener is (Linux).
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((LOCALHOST, port))
        except OSError as exc:
            raise InputError(f"inspect: port {port} on {LOCALHOST} is already in use by another "
                             f"program ({exc.strerror}); choose another --port") from None


def _rerun_command() -> list[str]:
    """The rerun binary itself where it can be found. `python -m rerun` runs it as a child and
    dies alone on SIGTERM, which would leave the server running with nobody to stop it."""
    if os.environ.get("RERUN_CLI_PATH"):
        return [os.environ["RERUN_CLI_PATH"]]
    try:
        import rerun_cli
    except ImportError:
        rerun_cli = None
    if rerun_cli is not None and sys.platform.startswith("linux"):
        exe = Path(rerun_cli.__file__).with_name("rerun")
        if exe.is_file():
            return [str(exe)]
    return [sys.executable, "-m", "rerun"]


# Run in the child before exec'ing the server: PR_SET_PDEATHSIG (kept across exec) makes the
# kernel SIGKILL it when we die, even by SIGKILL; the getppid check covers dying before prctl.
_LAUNCHER = ("import ctypes, os, sys; ctypes.CDLL(None).prctl(1, 9); "
             "os.getppid() == int(sys.argv[1]) or os._exit(1); os.execv(sys.argv[2], sys.argv[2:])")


def _die_with_parent(cmd: list[str]) -> list[str]:
    # The death signal follows the thread that forks the child: only the main thread lives as
    # long as this process.
    if not sys.platform.startswith("linux") or threading.current_thread() is not threading.main_thread():
        return cmd
    return [sys.executable, "-c", _LAUNCHER, str(os.getpid()), *cmd]


def _wait_until_listening(proc: subprocess.Popen, port: int, cmd: list[str]) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise InputError(f"inspect: `{' '.join(cmd)}` exited with {proc.returncode} before "
                             f"listening on {LOCALHOST}:{port} (is port {port} taken? try --port)")
        if _listens(proc.pid, port):
            return
        time.sleep(0.1)
    raise InputError(f"inspect: the rerun viewer/server did not listen on {LOCALHOST}:{port} in "
                     f"{START_TIMEOUT_S:.0f} s")


def _listens(pid: int, port: int) -> bool:
    """Whether process `pid` (or a descendant) holds the socket listening on LOCALHOST:port.
    Without Linux's /proc, whether anything accepts there (after the free-port check)."""
    try:
        listening = _listening_inodes(port)
    except OSError:
        with socket.socket() as s:
            return s.connect_ex((LOCALHOST, port)) == 0
    return bool(listening) and any(listening & _socket_inodes(p) for p in _process_tree(pid))


def _listening_inodes(port: int) -> set[str]:
    addr = struct.unpack("=I", socket.inet_aton(LOCALHOST))[0]  # /proc prints it in host order
    local = f"{addr:08X}:{port:04X}"
    with open("/proc/net/tcp") as f:
        rows = [line.split() for line in f][1:]
    return {r[9] for r in rows if len(r) > 9 and r[1] == local and r[3] == "0A"}  # 0A: LISTEN


def _socket_inodes(pid: int) -> set[str]:
    inodes = set()
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return inodes
    for fd in fds:
        try:
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    return inodes


def _process_tree(pid: int) -> list[int]:
    pids, i = [pid], 0
    while i < len(pids):
        try:
            with open(f"/proc/{pids[i]}/task/{pids[i]}/children") as f:
                pids += [int(c) for c in f.read().split()]
        except OSError:
            pass
        i += 1
    return pids
