"""Where a recording goes: a .rrd file, a spawned viewer, or a local gRPC server.

`--spawn` and `--serve` start the rerun CLI that ships with rerun-sdk (`python -m rerun`) bound to
127.0.0.1 and connect the SDK to it: the SDK's own `serve_grpc`/`spawn` listen on 0.0.0.0, which
would expose the data to the network.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import rerun as rr

from ..errors import InputError

LOCALHOST = "127.0.0.1"


@dataclass
class Recording:
    rec: rr.RecordingStream
    server: subprocess.Popen | None = None   # the --serve proxy, kept alive until close()
    notes: list[str] = field(default_factory=list)

    def close(self, wait: bool = False) -> None:
        """Flush everything; with a --serve proxy, wait (for Ctrl+C) when asked, then stop it."""
        self.rec.flush()
        if self.server is not None and wait:
            try:
                self.server.wait()
            except KeyboardInterrupt:
                pass
        self.rec.disconnect()
        if self.server is not None:
            self.server.terminate()
            self.server.wait(timeout=10)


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
        Path(save).parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(save)))
        out.notes.append(f"saved {save}")
    if spawn or serve:
        args = ["--serve-grpc"] if serve else []
        proc = _start_cli(args + ["--bind", LOCALHOST, "--port", str(port)], port, detach=spawn)
        url = f"rerun+http://{LOCALHOST}:{port}/proxy"
        sinks.append(rr.GrpcSink(url))
        out.server = proc if serve else None
        out.notes.append(f"serving {url} (open it with: rerun {url}); Ctrl+C stops" if serve
                         else f"viewer on {url}")
    rec.set_sinks(*sinks)
    return out


def _start_cli(args: list[str], port: int, detach: bool) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "rerun", *args]
    proc = subprocess.Popen(cmd, start_new_session=detach, stdout=subprocess.DEVNULL)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise InputError(f"inspect: `{' '.join(cmd)}` exited with {proc.returncode} "
                             f"(is port {port} taken? try --port)")
        with socket.socket() as s:
            if s.connect_ex((LOCALHOST, port)) == 0:
                return proc
        time.sleep(0.2)
    proc.terminate()
    raise InputError(f"inspect: the rerun viewer/server did not listen on {LOCALHOST}:{port} in 20 s")
