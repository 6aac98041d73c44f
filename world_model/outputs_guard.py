"""The one check every world-model command runs on the paths it will write, before any work:
no output replaces a dataset's or a run folder's files, and none lies under a regular file.

- `check_json_output(path, option)`: a `--json` file. It may be new, or replace an earlier JSON
  output; it may not be a folder, nor replace a file of a dataset folder (one holding
  manifest.json) or of a run or model folder (checkpoints/, train_config.json, *.safetensors):
  their own files (OWN_FILES) and anything in their subfolders; nor any existing file that is not
  JSON (`--json DATASET/manifest.json` replaced a manifest before).
- `check_new_folder(path, option)`: an output dataset folder (`generate`, `sample --out`): absent
  or empty, as the writer requires at the end, but checked before the sampling.
- `check_owned_folder(path, option, inputs)`: a folder a command rewrites on each run
  (`reconstruct --out`, `evaluate --report`, `policy evaluate --videos`): it may exist, but not as
  a dataset or run folder, nor as an input or a folder holding one.
- `check_file_output(path, option)`: any other output file (`--rrd`): the same rules as --json
  but for the content of a file it replaces.
In all four, a regular file where a folder must be (`--json notes.txt/out.json`) is refused.
"""

from __future__ import annotations

import json
from pathlib import Path

from dataengine.api import InputError

MAX_REPLACED_JSON = 64 << 20      # an earlier --json output is read back to check it is JSON
ANCESTORS_CHECKED = 3             # shards and checkpoints sit at most this deep in their folder
# The files that make a dataset, run or model folder what it is (the rest of their top level may
# hold earlier --json outputs, e.g. RUN/eval.json, which a rerun replaces).
OWN_FILES = {"manifest.json", "train_config.json", "config.json", "model_index.json", "generation.json",
             "summary.json", "metrics.jsonl", "latest"}


def owner_kind(folder: Path) -> str | None:
    """'a dataset folder', 'a run folder' or None: what a folder is, from the files that make it."""
    try:
        if (folder / "manifest.json").is_file():
            return "a dataset folder"
        if (folder / "checkpoints").is_dir() or (folder / "train_config.json").is_file() \
                or (folder / "model_index.json").is_file() or any(folder.glob("*.safetensors")):
            return "a run folder"
    except OSError:
        return None
    return None


def _check_parents(path: Path, option: str) -> None:
    """The nearest existing ancestor must be a folder (else mkdir fails after the work)."""
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f"{option} {path}: {parent} is a regular file, not a folder")
            return


def _owning_folder(path: Path) -> tuple[Path, str] | None:
    """The dataset or run folder among the first ANCESTORS_CHECKED ancestors of `path`, if any."""
    for parent in list(path.resolve().parents)[:ANCESTORS_CHECKED]:
        kind = owner_kind(parent)
        if kind:
            return parent, kind
    return None


def check_file_output(path: Path, option: str) -> bool:
    """Refuse an output file path that is a folder, lies under a regular file, or would replace
    a dataset's or run folder's own file; True when the path exists (and may be replaced)."""
    path = Path(path)
    _check_parents(path, option)
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder; expected a file name")
    if not path.exists() and not path.is_symlink():
        return False
    owner, real = _owning_folder(path), path.resolve()     # a link is judged by what it points to
    if owner is not None and (real.name in OWN_FILES or owner[0] != real.parent):
        raise InputError(f"{option} {path}: exists and belongs to {owner[1]} ({owner[0]}); "
                         "write the results outside it")
    return True


def check_json_output(path: Path, option: str = "--json") -> None:
    """Refuse (InputError, exit 2) a --json path that would replace anything but an earlier JSON
    output outside dataset and run folders; see the module docstring."""
    path = Path(path)
    if not check_file_output(path, option):
        return
    if not path.is_file() or path.stat().st_size > MAX_REPLACED_JSON or not _is_json(path):
        raise InputError(f"{option} {path}: exists and is not an earlier JSON output; "
                         "not replaced (remove it or choose another path)")


def _is_json(path: Path) -> bool:
    try:
        json.loads(path.read_bytes())
    except (OSError, ValueError):
        return False
    return True


def check_new_folder(path: Path, option: str = "--out") -> None:
    """Refuse an output folder that exists with anything in it, or a path under a regular file."""
    path = Path(path)
    _check_parents(path, option)
    if path.exists() and not (path.is_dir() and not any(path.iterdir())):
        kind = owner_kind(path) if path.is_dir() else None
        raise InputError(f"{option} {path}: exists" + (f" and is {kind}" if kind else "")
                         + "; remove it or choose another path (outputs never replace a folder)")


def check_owned_folder(path: Path, option: str, inputs=()) -> None:
    """Refuse an output folder that is a regular file, lies under one, is a dataset or run
    folder, or is (or holds) one of the command's inputs."""
    path = Path(path)
    _check_parents(path, option)
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {path}: exists and is not a folder")
    if path.is_dir() and owner_kind(path):
        raise InputError(f"{option} {path}: is {owner_kind(path)}; outputs never go into one "
                         "(choose a new folder)")
    out = path.resolve()
    for given in inputs:
        src = Path(given).resolve()
        if src == out or out in src.parents:
            raise InputError(f"{option} {path}: holds the input {given}; choose a folder outside it")


def exit_on_bad_json_output(path, option: str = "--json") -> None:
    """For scripts without the CLIs' error handling (benchmarks/): check_json_output's error as
    an `error:` line and exit status 2. None (no --json) passes."""
    import sys

    if path is None or path == "":
        return
    try:
        check_json_output(Path(path), option)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
