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

from dataengine.errors import InputError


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
    """A run folder is continued only with --resume and the same data and configuration."""
    saved = Path(out) / "train_config.json"
    if not saved.is_file():
        return
    if not resume:
        raise InputError(f"{out}: holds a training run; pass --resume to continue it or choose another --out")
    if json.loads(saved.read_text()) != json.loads(json.dumps(spec)):
        raise InputError(f"{out}: was trained with another configuration or data ({saved}); resume with the same")
