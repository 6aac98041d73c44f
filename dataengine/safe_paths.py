"""Names from data used in file names, and OS errors of outputs, turned into the CLI's errors.

Names come from untrusted metadata (a shard anyone can write), so a name is used in a path only
if it is one plain component: refused, not rewritten, because rewriting could map two cameras
onto one file and would silently change the feature keys a reader looks up.
"""

from __future__ import annotations

import errno
import os
import re
from pathlib import Path

from .errors import DataEngineError, InputError

MAX_NAME = 100
_SAFE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
# The output path itself is wrong (the user's choice): bad usage, exit 2. Anything else (a full
# disk, an I/O error) means the command could not finish: exit 1.
_USAGE_ERRNOS = {errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOTDIR, errno.EISDIR,
                 errno.EEXIST, errno.ENAMETOOLONG, errno.ENOENT}


def check_name(name, where: str) -> str:
    """`name` if it can be one path component; InputError naming `where` (sample and field)."""
    if not isinstance(name, str) or len(name) > MAX_NAME or not _SAFE.fullmatch(name) or ".." in name:
        shown = repr(name) if len(repr(name)) <= 80 else repr(name)[:77] + "..."
        raise InputError(f"{where}: {shown} cannot be used in a file name (letters, digits, '_', "
                         f"'-' and '.', not starting with '.', no '..', at most {MAX_NAME} characters)")
    return name


def inside(root: Path, rel: str) -> Path:
    """root / rel, refused if it resolves outside root (a second guard behind check_name)."""
    root = Path(root).resolve()
    path = (root / rel).resolve()
    if path != root and root not in path.parents:
        raise InputError(f"{rel!r}: resolves outside the output folder {root}")
    return path


def output_error(exc: OSError, what: str, hint: str = "") -> DataEngineError:
    """The CLI error for an OSError while writing output: `what` (e.g. "OUT: cannot write
    output"), errno's text and the file, then `hint`."""
    detail = f"{exc.strerror}: {exc.filename}" if exc.strerror and exc.filename else str(exc)
    cls = InputError if _errno(exc) in _USAGE_ERRNOS else DataEngineError
    return cls(f"{what} ({detail}){hint}")


def _errno(exc: OSError) -> int | None:
    """errno, also from errors raised by Rust writers (foxglove), which only say "(os error N)"."""
    if exc.errno is not None:
        return exc.errno
    m = re.search(r"os error (\d+)", str(exc))
    return int(m.group(1)) if m else None


def pid_alive(pid: int) -> bool:
    """Whether a process with this id exists (one we may not signal counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
