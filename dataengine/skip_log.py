"""The loader's record of skipped samples, shared by the process that opened the dataset and every
DataLoader worker (fork or spawn) and rank on the machine.

Each lost sample is one JSON line appended to one file with a single O_APPEND write (atomic for
regular files on Linux), so entries from concurrent workers never interleave and the parent reads
them after (or during) iteration: `ClipDataset.errors`. A file, not a multiprocessing queue: a
queue's feeder thread can block a worker's exit when nobody drains it, and then the DataLoader
kills the worker and its entries are lost.
"""

from __future__ import annotations

import json
import os
import tempfile
import weakref
from pathlib import Path


class SkipLog:
    def __init__(self, path: str | Path | None = None):
        if path is None:
            fd, name = tempfile.mkstemp(prefix="dataengine-skipped-", suffix=".jsonl")
            os.close(fd)
            self.path = name
            # Removed when the opening process drops the dataset; workers get a pickled copy
            # without this finalizer, so they never remove the parent's file.
            weakref.finalize(self, _remove, name, os.getpid())
        else:
            self.path = str(path)
            Path(self.path).touch()

    def __getstate__(self):
        return {"path": self.path}

    def __setstate__(self, state):
        self.path = state["path"]

    def add(self, message: str, epoch: int) -> None:
        line = json.dumps({"epoch": epoch, "pid": os.getpid(), "error": message}) + "\n"
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o600)
        try:
            os.write(fd, line.encode())
        finally:
            os.close(fd)

    def entries(self) -> list[dict]:
        try:
            text = Path(self.path).read_text()
        except FileNotFoundError:
            return []
        return [json.loads(line) for line in text.splitlines() if line.strip()]

    def clear(self) -> None:
        Path(self.path).write_text("")


def _remove(path: str, owner: int) -> None:
    if os.getpid() == owner:
        Path(path).unlink(missing_ok=True)
