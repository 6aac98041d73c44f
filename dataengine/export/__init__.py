"""Interchange: export a dataset to LeRobot v3 or MCAP (docs/interchange.md)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from ..errors import InputError


def export(source, to: str, out, episodes: int | None = None,
           modalities: list[str] | None = None, fps: int | None = None) -> str:
    """Export `source` (a dataset folder or URL) to format `to`; returns a one-line summary.

    The export is written under a hidden temporary name next to `out` and renamed when complete,
    so a failed or interrupted export never leaves a partial result under the final name.
    """
    if to not in ("lerobot", "mcap"):
        raise InputError(f"export: unknown target {to!r}; known: lerobot, mcap")
    out = Path(out)
    if out.exists() and (out.is_file() or any(out.iterdir())):
        raise InputError(f"{out}: output exists; remove it or choose another path")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        if to == "mcap":
            from .mcap import export_mcap

            summary = export_mcap(source, tmp, episodes)
        else:
            from .lerobot import export_lerobot

            summary = export_lerobot(source, tmp, episodes, modalities, fps)
        if out.exists():
            out.rmdir()   # an empty folder the user made for us
        os.replace(tmp, out)
    finally:
        if tmp.is_dir():
            shutil.rmtree(tmp)
        elif tmp.exists():
            tmp.unlink()
    return summary.replace(str(tmp), str(out))
