"""One process trains into a run folder at a time: RUN/.lock, held with flock(2) while training.

The kernel drops an flock when its process ends, however it ends (SIGKILL included), so a lock
left by a dead process is never mistaken for a live one, and two processes racing for a stale lock
cannot both win (a PID file checked with kill(pid, 0) could be taken by both, or by a reused PID).
The file holds the holder's PID and host so that the refusal names them; it is emptied, not
removed, on release (removing it would let a third process lock a new file while a second still
waits on the old one). A non-empty file that nobody holds was left by a process that died while
training: it is taken over with a note on stderr.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import sys
from pathlib import Path

from ..errors import InputError

LOCK_NAME = ".lock"


class RunLock:
    """`with RunLock(run):` ... ; InputError (exit 2) naming the holder when another process has it."""

    def __init__(self, run: Path, what: str = "training"):
        self.run, self.what = Path(run), what
        self.path = self.run / LOCK_NAME
        self._fd: int | None = None

    def acquire(self) -> RunLock:
        try:
            self.run.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:          # under a regular file, read-only, ...: before any work
            raise InputError(f"{self.run}: cannot hold a run folder ({exc.strerror or exc})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise InputError(f"{self.run}: another process is {self.what} into this folder "
                             f"({_describe(holder)}, {self.path}); wait for it to finish or choose "
                             "another --out") from None
        left = _holder(fd)
        if left.get("pid") not in (None, os.getpid()):
            print(f"note: {self.path}: taking over the lock of process {_describe(left)}, which is no "
                  "longer running (it stopped without releasing it)", file=sys.stderr)
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname()}).encode(), 0)
        os.fsync(fd)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            os.ftruncate(self._fd, 0)        # emptied while still held: nobody reads a stale holder
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _holder(fd: int) -> dict:
    """What the lock file says about its holder ({} when empty or unreadable: it is only a note)."""
    raw = os.pread(fd, 4096, 0)
    try:
        holder = json.loads(raw) if raw.strip() else {}
    except ValueError:
        return {"pid": "unknown"}
    return holder if isinstance(holder, dict) else {"pid": "unknown"}


def _describe(holder: dict) -> str:
    pid, host = holder.get("pid", "unknown"), holder.get("host")
    return f"PID {pid}" + (f" on {host}" if host and host != socket.gethostname() else "")
