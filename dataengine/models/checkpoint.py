"""Checkpoint folders: tensors as safetensors, everything else as JSON, written under a temporary
name and renamed, so a killed run never leaves a half-written checkpoint under the final name.

    RUN/checkpoints/step-000100/
        config.json        what built the model (preset, sizes) and the step
        <name>.safetensors one file per state dict (model, ema, ...)
        state.json         small non-tensor state (step, RNG seeds, data position, ...)
    RUN/checkpoints/latest  the name of the newest complete checkpoint (a one-line text file)
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from ..errors import InputError
from ..shards import atomic_write_bytes, fsync_dir

LATEST = "latest"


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


def latest_checkpoint(run: Path) -> Path | None:
    """The newest complete checkpoint of a run folder, or None when it has none."""
    pointer = Path(run) / "checkpoints" / LATEST
    if not pointer.is_file():
        return None
    folder = pointer.parent / pointer.read_text().strip()
    if not (folder / "config.json").is_file():
        raise InputError(f"{pointer}: names {folder.name}, which is not a complete checkpoint")
    return folder


def load_checkpoint(folder: Path, names: tuple[str, ...]) -> tuple[dict[str, dict], dict, dict]:
    """(state dicts by name, config, state) of a checkpoint folder; InputError naming a missing file."""
    from safetensors.torch import load_file

    folder = Path(folder)
    tensors = {}
    for name in names:
        path = folder / f"{name}.safetensors"
        if not path.is_file():
            raise InputError(f"{folder}: checkpoint has no {path.name}")
        tensors[name] = load_file(str(path))
    config = json.loads((folder / "config.json").read_text())
    state = json.loads((folder / "state.json").read_text()) if (folder / "state.json").is_file() else {}
    return tensors, config, state
