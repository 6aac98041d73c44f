"""Interchange: export a dataset to LeRobot v3 or MCAP (docs/interchange.md)."""

from __future__ import annotations

import errno
import os
import re
import shutil
from pathlib import Path

from ..errors import InputError
from ..safe_paths import output_error, pid_alive


def export(source, to: str, out, episodes: int | None = None,
           modalities: list[str] | None = None, fps: int | None = None) -> str:
    """Export `source` (a dataset folder or URL) to format `to`; returns a one-line summary.

    The export is written under a hidden temporary name next to `out` and renamed when complete,
    so a failed or interrupted export never leaves a partial result under the final name.
    Temporary folders of earlier exports to `out` whose process is gone (killed) are removed first.
    """
    if to not in ("lerobot", "mcap"):
        raise InputError(f"export: unknown target {to!r}; known: lerobot, mcap")
    out = Path(out)
    if out.exists() and (out.is_file() or any(out.iterdir())):
        raise InputError(f"{out}: output exists; remove it or choose another path")
    made = _missing_parents(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        _remove_stale_temps(out)
    except OSError as exc:
        _remove_empty(made)
        raise output_error(exc, f"{out}: cannot write output") from None
    tmp = _temp_name(out)
    try:
        summary = _write(source, to, tmp, episodes, modalities, fps)
        _publish(tmp, out)
    except OSError as exc:
        raise output_error(exc, f"{out}: cannot write output") from None
    finally:
        _remove(tmp)
        if not out.exists():
            _remove_empty(made)   # a failed export leaves no folders it created either
    return summary.replace(str(tmp), str(out))


def _write(source, to: str, tmp: Path, episodes, modalities, fps) -> str:
    if to == "mcap":
        from .mcap import export_mcap

        return export_mcap(source, tmp, episodes)
    from .lerobot import export_lerobot

    return export_lerobot(source, tmp, episodes, modalities, fps)


def _temp_name(out: Path) -> Path:
    return out.with_name(f".{out.name}.{os.getpid()}.tmp")


def _remove_stale_temps(out: Path) -> None:
    """Delete `.<name>.<pid>.tmp` left by an export to the same `out` that was killed (its pid
    is gone) and our own pid's (a reused pid): both can only hold a partial export."""
    pattern = re.compile(re.escape(f".{out.name}.") + r"([1-9][0-9]*)\.tmp")
    for path in out.parent.iterdir():
        m = pattern.fullmatch(path.name)
        if m and (int(m.group(1)) == os.getpid() or not pid_alive(int(m.group(1)))):
            _remove(path)


def _publish(tmp: Path, out: Path) -> None:
    """Rename the complete export to `out`, never replacing an output that appeared meanwhile
    (os.replace would silently overwrite a file; a hard link fails if `out` exists)."""
    if tmp.is_dir():
        try:
            if out.exists():
                out.rmdir()   # an empty folder the user made for us; a non-empty one fails here
            os.rename(tmp, out)
        except OSError as exc:
            if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                raise
            raise InputError(f"{out}: output appeared while exporting; the export was discarded") from None
        return
    try:
        os.link(tmp, out)
    except FileExistsError:
        raise InputError(f"{out}: output appeared while exporting; the export was discarded") from None
    except OSError:   # no hard links on this file system: the plain rename, after one more check
        if out.exists():
            raise InputError(f"{out}: output appeared while exporting; the export was discarded") from None
        os.replace(tmp, out)
        return
    tmp.unlink()


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    elif path.exists() or path.is_symlink():
        path.unlink(missing_ok=True)


def _missing_parents(out: Path) -> list[Path]:
    """The folders above `out` that do not exist yet, deepest first."""
    missing = []
    for parent in out.absolute().parents:
        if parent.exists():
            if not parent.is_dir():   # mkdir would say "File exists", which misleads
                raise InputError(f"{out}: {parent} is a file, not a folder")
            break
        missing.append(parent)
    return missing


def _remove_empty(folders: list[Path]) -> None:
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            return   # not empty (someone else writes there) or already gone
