"""What a training checkpoint holds besides the weights, in forms that safetensors and JSON take:
the optimizer state flattened to named tensors plus a JSON sidecar, and the run folder's identity
(a run is continued only with --resume and the same data and configuration).

Optimizer state is keyed by parameter name ("transformer.proj_out.weight.exp_avg"), not by index,
so the same checkpoint loads with or without FSDP and on any number of ranks (distributed.py).
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from dataengine.api import InputError, LATEST, atomic_write_bytes, checkpoint_folders, read_json


def flatten_optimizer(opt_state: dict) -> tuple[dict[str, torch.Tensor], dict]:
    """(tensors "<param>.<field>", JSON-able rest: param groups and non-tensor fields)."""
    tensors, scalars = {}, {}
    for name, fields in opt_state["state"].items():
        for field, value in fields.items():
            if torch.is_tensor(value):
                tensors[f"{name}.{field}"] = value
            else:
                scalars.setdefault(str(name), {})[field] = value
    return tensors, {"param_groups": opt_state["param_groups"], "scalars": scalars}


def unflatten_optimizer(tensors: dict[str, torch.Tensor], meta: dict) -> dict:
    state: dict[str, dict] = {}
    for key, value in tensors.items():
        name, field = key.rsplit(".", 1)       # parameter names have dots, field names do not
        state.setdefault(name, {})[field] = value
    for name, scalars in meta["scalars"].items():
        state.setdefault(name, {}).update(scalars)
    return {"state": state, "param_groups": meta["param_groups"]}


def check_run_folder(out: Path, spec: dict, resume: bool) -> None:
    """A run folder is continued only with --resume and the same data and configuration. A folder
    without a checkpoint holds no run yet (a training that failed before its first checkpoint,
    on bad data say, must not refuse the same command again)."""
    saved = Path(out) / "train_config.json"
    if not has_checkpoint(out):
        return
    if not resume:
        raise InputError(f"{out}: holds a training run; pass --resume to continue it or choose another --out")
    if not saved.is_file():
        return          # checkpoints without the record: resume checks them against the model itself
    try:
        recorded = read_json(saved)
    except InputError as exc:
        raise InputError(f"{exc}; it records the run's identity: restore it or choose another --out") from None
    if recorded != json.loads(json.dumps(spec)):
        raise InputError(f"{out}: was trained with another configuration or data ({saved}); resume with the same")


def has_checkpoint(out: Path) -> bool:
    return (Path(out) / "checkpoints" / LATEST).exists() or bool(checkpoint_folders(out))


def keep_metrics_until(path: Path, step: int) -> int:
    """Cut RUN/metrics.jsonl back to the rows of steps 1..`step` (what the checkpoint resumed from
    has trained): rows past it are trained again and logged again, and a row a killed run left
    half-written is dropped. Returns the rows dropped."""
    path = Path(path)
    if not path.is_file():
        return 0
    kept, dropped = [], 0
    for line in path.read_bytes().splitlines():
        try:
            row = json.loads(line)
            keep = isinstance(row, dict) and isinstance(row.get("step"), int) and row["step"] <= step
        except ValueError:
            keep = False
        if keep:
            kept.append(line)
        dropped += not keep
    if dropped:
        atomic_write_bytes(path, b"".join(line + b"\n" for line in kept))
    return dropped
