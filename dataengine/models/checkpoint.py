"""Checkpoint folders: tensors as safetensors, everything else as JSON, written under a temporary
name and renamed, so a killed run never leaves a half-written checkpoint under the final name.

    RUN/checkpoints/step-000100/
        config.json        what built the model (preset, sizes) and the step
        <name>.safetensors one file per state dict (model, ema, ...)
        state.json         small non-tensor state (step, RNG seeds, data position, ...)
    RUN/checkpoints/latest  the name of the newest complete checkpoint (a one-line text file)

A run folder may come from elsewhere: `latest` must name a step folder beside it, the JSON files
are size- and nesting-bounded, and every safetensors header is checked (safetensors_header.py),
against the tensors the caller's model expects where it says, before a byte of weights is loaded.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

from ..errors import InputError
from ..limits import short_repr
from ..safe_json import load_json
from ..shards import atomic_write_bytes, fsync_dir
from .safetensors_header import TensorEntry, check_tensors, read_header

LATEST = "latest"
STEP_NAME = re.compile(r"step-(\d{6,12})")
MAX_CONFIG_BYTES = 16 << 20      # config.json: a model description (a policy's per-task ranges)
MAX_STATE_BYTES = 64 << 20       # state.json: a policy run keeps its loss history there
_TEMPORARY = re.compile(r"\..+\.(\d+)\.tmp")     # save_checkpoint's folders, atomic_write_bytes' files


def save_checkpoint(run: Path, step: int, tensors: dict[str, dict], config: dict, state: dict) -> Path:
    """Write checkpoint `step` (state dicts by name, config, state) and point `latest` at it."""
    from safetensors.torch import save_file

    root = Path(run) / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    final = root / f"step-{step:06d}"
    tmp = root / f".{final.name}.{os.getpid()}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    for name, tensor_dict in tensors.items():
        save_file({k: v.detach().cpu().contiguous() for k, v in tensor_dict.items()},
                  str(tmp / f"{name}.safetensors"))
    (tmp / "config.json").write_text(json.dumps(config, indent=1, sort_keys=True))
    (tmp / "state.json").write_text(json.dumps(state, indent=1, sort_keys=True))
    for f in tmp.iterdir():
        with open(f, "rb") as fh:
            os.fsync(fh.fileno())
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    fsync_dir(root)
    atomic_write_bytes(root / LATEST, final.name.encode())
    return final


def remove_temporaries(run: Path) -> list[Path]:
    """Remove the temporaries other processes left in RUN and RUN/checkpoints (a run killed inside
    a checkpoint or metadata write); call it holding the run's lock (run_lock.py), so that none of
    them is being written."""
    gone = []
    for root in (Path(run), Path(run) / "checkpoints"):
        for p in (root.iterdir() if root.is_dir() else []):
            if (m := _TEMPORARY.fullmatch(p.name)) and int(m.group(1)) != os.getpid():
                if p.is_dir():
                    shutil.rmtree(p, ignore_errors=True)
                else:
                    p.unlink(missing_ok=True)
                gone.append(p)
    return gone


def latest_checkpoint(run: Path) -> Path | None:
    """The newest complete checkpoint of a run folder, or None when it has none; InputError when
    `latest` names anything but a complete step folder beside it."""
    pointer = Path(run) / "checkpoints" / LATEST
    if not pointer.is_file():
        return None
    with open(pointer, "rb") as f:
        raw = f.read(64)
    name = raw.decode("utf-8", "replace").strip()
    if not STEP_NAME.fullmatch(name):
        raise InputError(f"{pointer}: names {short_repr(name)}, expected a checkpoint folder step-NNNNNN beside it")
    folder = pointer.parent / name
    if not (folder / "config.json").is_file():
        raise InputError(f"{pointer}: names {folder.name}, which is not a complete checkpoint")
    return folder


def checkpoint_folders(run: Path) -> list[Path]:
    """The complete step folders of RUN, newest first (for going back past a damaged one)."""
    root = Path(run) / "checkpoints"
    found = [p for p in (root.iterdir() if root.is_dir() else [])
             if STEP_NAME.fullmatch(p.name) and p.is_dir() and (p / "config.json").is_file()]
    return sorted(found, key=lambda p: int(p.name.split("-")[1]), reverse=True)


def step_of(folder: Path) -> int:
    return int(STEP_NAME.fullmatch(Path(folder).name).group(1))


def read_json(path: Path, max_bytes: int = MAX_CONFIG_BYTES):
    """A checkpoint's JSON file: bounded size and nesting, finite numbers; InputError naming it."""
    path = Path(path)
    size = path.stat().st_size
    if size > max_bytes:
        raise InputError(f"{path}: {size} bytes, more than the {max_bytes} a checkpoint's JSON may hold")
    try:
        return load_json(path.read_bytes(), str(path))
    except ValueError as exc:
        raise InputError(str(exc)) from None


def read_config(folder: Path) -> dict:
    config = read_json(Path(folder) / "config.json")
    if not isinstance(config, dict):
        raise InputError(f"{Path(folder) / 'config.json'}: expected a JSON object, got {type(config).__name__}")
    return config


def load_checkpoint(folder: Path, names: tuple[str, ...],
                    expected: dict[str, dict[str, TensorEntry]] | None = None,
                    subset: tuple[str, ...] = ()) -> tuple[dict[str, dict], dict, dict]:
    """(state dicts by name, config, state) of a checkpoint folder; InputError naming a missing
    or damaged file. `expected`: per name, the tensors the caller's model has (names in `subset`
    may hold fewer, as an optimizer's state does); checked from the headers before loading."""
    from safetensors.torch import load_file

    folder = Path(folder)
    config = read_config(folder)
    state_path = folder / "state.json"
    state = read_json(state_path, MAX_STATE_BYTES) if state_path.is_file() else {}
    if not isinstance(state, dict):
        raise InputError(f"{state_path}: expected a JSON object, got {type(state).__name__}")
    tensors = {}
    for name in names:
        path = folder / f"{name}.safetensors"
        if not path.is_file():
            raise InputError(f"{path}: missing (the checkpoint holds no {path.name})")
        found = read_header(path)
        if expected is not None and name in expected:
            check_tensors(path, found, expected[name], subset=name in subset)
        try:
            tensors[name] = load_file(str(path))
        except Exception as exc:        # the header was checked; what is left is the library's word
            raise InputError(f"{path}: unreadable safetensors file ({short_repr(str(exc))})") from None
    return tensors, config, state
