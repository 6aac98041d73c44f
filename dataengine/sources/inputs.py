"""Expanding a source's `paths` (files, folders, glob patterns) into a sorted list of inputs.

Every input keeps a short relative name (its path below the folder or pattern it came from, or its
file name) because samples must not carry absolute paths; the full path stays in memory only.
"""

from __future__ import annotations

import glob
import os
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError

VIDEO_EXTENSIONS = (".mp4", ".avi", ".mkv", ".webm", ".mov", ".m4v")
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
MCAP_EXTENSIONS = (".mcap",)


@dataclass(frozen=True)
class InputItem:
    path: Path          # where to read it
    name: str           # relative, for ids and metadata (no absolute paths in samples)


def expand_files(paths: list[str], extensions: tuple[str, ...], what: str) -> list[InputItem]:
    """Files with one of `extensions`: given directly, found in folders (recursively) or by glob."""
    items: dict[Path, InputItem] = {}
    for entry in paths:
        for path, name in _expand_entry(entry, lambda p: p.is_file() and _has_ext(p, extensions)):
            items.setdefault(path, InputItem(path, name))
    if not items:
        raise InputError(f"no {what} found in {paths} (extensions {', '.join(extensions)})")
    return sorted(items.values(), key=lambda it: (it.name, str(it.path)))


def expand_folders(paths: list[str], what: str, exclude_names: tuple[str, ...] = ()) -> list[InputItem]:
    """Folders that directly hold image files: given directly, below a folder, or by glob.
    Folders named in `exclude_names` (e.g. a `depth/` subfolder of an episode) are not episodes."""
    items: dict[Path, InputItem] = {}
    accept = lambda p: p.name not in exclude_names and _holds_images(p)  # noqa: E731
    for entry in paths:
        for path, name in _expand_entry(entry, accept, want_dirs=True):
            items.setdefault(path, InputItem(path, name))
    if not items:
        raise InputError(f"no {what} found in {paths} (folders holding "
                         f"{'/'.join(e.lstrip('.') for e in IMAGE_EXTENSIONS)} files)")
    return sorted(items.values(), key=lambda it: (it.name, str(it.path)))


def _expand_entry(entry: str, accept, want_dirs: bool = False):
    entry_path = Path(os.path.expanduser(entry))
    if glob.has_magic(entry):
        base = Path(os.path.expanduser(entry.split("*")[0].split("?")[0].split("[")[0])).parent
        for match in sorted(glob.glob(os.path.expanduser(entry), recursive=True)):
            p = Path(match)
            if accept(p):
                yield p.resolve(), _relative(p, base)
        return
    if not entry_path.exists():
        raise InputError(f"{entry}: no such file or folder")
    if accept(entry_path):
        yield entry_path.resolve(), entry_path.name
        return
    if entry_path.is_dir():
        candidates = [entry_path, *sorted(entry_path.rglob("*"))] if want_dirs else \
            sorted(entry_path.rglob("*"))
        for p in candidates:
            if accept(p) and not any(part.startswith(".") for part in p.relative_to(entry_path).parts):
                yield p.resolve(), _relative(p, entry_path) if p != entry_path else p.name


def _relative(p: Path, base: Path) -> str:
    try:
        return p.relative_to(base).as_posix()
    except ValueError:
        return p.name


def _has_ext(p: Path, extensions) -> bool:
    return p.suffix.lower() in extensions


def _holds_images(p: Path) -> bool:
    return p.is_dir() and any(_has_ext(c, IMAGE_EXTENSIONS) and c.is_file() for c in p.iterdir())
