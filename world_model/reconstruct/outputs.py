"""What `world-model reconstruct` writes into --out: clip folders and summary.json, kept true at
every moment.

A run owns its --out folder: it first removes the earlier run's summary.json (so the folder cannot
look like the earlier run's), then the earlier run's clip folders, then writes an empty summary
with "complete": false. After each clip's files are written the summary is rewritten (temporary
name, fsync, rename) with that clip added; the last write says "complete": true. So at any moment
summary.json lists only clips whose files are complete on disk, and says whether the run finished:
a killed run leaves a true partial summary.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np

from dataengine.api import InputError

SUMMARY = "summary.json"
# What write_clip leaves in a clip folder, temporaries (".<name>.<pid>.tmp") included.
CLIP_FILE = re.compile(r"depth\.npy|frame_\d{6}\.ply|\..+\.\d+\.tmp")


def check_destinations(out: Path, source: str, rrd: Path | None) -> None:
    """Before any work: --out is no dataset or run folder, holds no input and lies under no
    regular file; --rrd replaces no dataset's or run's file (world_model/outputs_guard.py)."""
    from world_model.outputs_guard import check_file_output, check_owned_folder

    check_owned_folder(out, "--out", [source])
    if rrd is not None:
        check_file_output(rrd, "--rrd")


def clip_folder(out: Path, key: str) -> Path:
    return out / key.replace("/", "_")


def write_clip(out: Path, key: str, res, no_ply: bool, rec=None, fps: float = 10.0) -> None:
    from dataengine.api import atomic_write_bytes, encode_npy

    from .pointcloud import log_rerun, write_clip_ply

    folder = clip_folder(out, key)
    folder.mkdir(parents=True, exist_ok=True)
    # Temporary name, fsync, rename: a killed run never leaves a truncated depth.npy behind.
    atomic_write_bytes(folder / "depth.npy", encode_npy(res.depth.astype(np.float32)))
    if not no_ply:
        write_clip_ply(folder, res.points, res.colors)
    if rec is not None:
        log_rerun(res.points, res.colors, entity=f"{key}/world/points", fps=fps, rec=rec)


def clear_previous_run(out: Path) -> None:
    """The earlier run's summary.json goes first, then its clip folders (see the module docstring)."""
    from dataengine.api import fsync_dir

    try:
        for path in [out / SUMMARY, *out.glob(f".{SUMMARY}.*.tmp")]:
            path.unlink(missing_ok=True)
        fsync_dir(out)   # the removal is durable before any new clip is
        for folder in sorted(out.iterdir()):
            if _is_clip_folder(folder):
                shutil.rmtree(folder)
    except OSError as exc:
        raise InputError(f"{out}: cannot remove the earlier run's outputs ({exc})") from None


def _is_clip_folder(folder: Path) -> bool:
    """Only folders holding nothing but clip files count: a user's own folder is never removed."""
    if not folder.is_dir() or folder.is_symlink():
        return False
    files = list(folder.iterdir())
    return bool(files) and all(f.is_file() and not f.is_symlink() and CLIP_FILE.fullmatch(f.name)
                               for f in files)


class Summary:
    """summary.json, rewritten atomically whenever a clip is added and once more at the end."""

    def __init__(self, out: Path, header: dict):
        self.path = out / SUMMARY
        self.data = {**header, "complete": False, "clips": {}}
        self._write()

    def add(self, key: str, entry: dict) -> None:
        self.data["clips"][key] = entry
        self._write()

    def finish(self) -> None:
        self.data["complete"] = True
        self._write()

    def _write(self) -> None:
        from dataengine.api import atomic_write_bytes

        atomic_write_bytes(self.path, json.dumps(self.data, indent=2).encode())
