"""`world-model train --resume`: the newest checkpoint of a run folder that is intact, checked
before any of it reaches the model, optimizer or noise generator.

A checkpoint may be damaged (a truncated, zero-byte, huge-header or sparse safetensors file,
tensors of another preset, a state.json or optimizer metadata edited or cut). Each is an
InputError naming the file and what is wrong; where an older complete checkpoint is intact, the
run continues from it and the damaged ones are named on stderr (metrics.jsonl is cut back to that
step by train.py, so no step is logged twice).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import torch
from pydantic import ConfigDict, Field, model_validator

from dataengine.api import (Finite, InputError, Strict, TensorEntry, checkpoint_folders, entries_of,
                            latest_checkpoint, load_checkpoint, read_config, step_of, validate)

from .train_state import unflatten_optimizer

OPTIMIZER_FIELDS = ("exp_avg", "exp_avg_sq", "max_exp_avg_sq", "step")
Scalar = bool | int | float | str | None


class ParamGroup(Strict):
    """One AdamW parameter group as torch's state dict writes it (a later torch's extra flags are
    taken if they are plain values)."""
    model_config = ConfigDict(extra="allow", strict=True, frozen=True)
    params: list[str] = Field(min_length=1)
    lr: float = Finite(ge=0)
    betas: tuple[float, float]
    eps: float = Finite(gt=0)
    weight_decay: float = Finite(ge=0)
    amsgrad: bool = False                 # AdamW's flags: a truthy string would change what step() does
    maximize: bool = False
    capturable: bool = False
    differentiable: bool = False
    decoupled_weight_decay: bool = True
    foreach: bool | None = None
    fused: bool | None = None

    @model_validator(mode="after")
    def _plain_extras(self):
        bad = [k for k, v in (self.model_extra or {}).items() if not isinstance(v, Scalar)]
        if bad:
            raise ValueError(f"param group field {bad[0]!r} is not a plain value")
        return self


class OptimizerMeta(Strict):
    param_groups: list[ParamGroup] = Field(min_length=1, max_length=64)
    scalars: dict[str, dict[str, Scalar]]


class TrainState(Strict):
    step: int = Field(ge=0, le=10**12)
    epoch: int = Field(ge=0, le=10**12)
    batch_in_epoch: int = Field(ge=0, le=10**12)
    optimizer_meta: OptimizerMeta


@dataclass
class RestorePoint:
    folder: Path
    model: dict
    ema: dict
    optimizer: dict            # torch's optimizer state dict, keyed by parameter names
    rng: torch.Tensor
    step: int
    epoch: int
    batch_in_epoch: int


def restore_point(run: Path, model: torch.nn.Module, gen: torch.Generator) -> RestorePoint | None:
    """The newest intact checkpoint of RUN (`latest` first), None when RUN has none; InputError
    naming the damage when none is intact."""
    try:
        latest, pointer_problem = latest_checkpoint(run), None
    except InputError as exc:
        latest, pointer_problem = None, exc
    candidates = ([latest] if latest else []) + [f for f in checkpoint_folders(run) if f != latest]
    if not candidates and pointer_problem is not None:
        raise pointer_problem
    damaged = [str(pointer_problem)] if pointer_problem is not None else []
    for folder in candidates:
        try:
            point = read_point(folder, model, gen)
        except InputError as exc:
            damaged.append(str(exc))
            continue
        for problem in damaged:
            print(f"warning: {problem}", file=sys.stderr)
        if damaged:
            print(f"warning: {run}: resuming from {folder.name}, the newest intact checkpoint", file=sys.stderr)
        return point
    if damaged:
        older = len(damaged) - 1
        raise InputError(damaged[0] + (f" (and the {older} older checkpoint{'s' if older > 1 else ''} "
                                       "damaged too)" if older else "; no other checkpoint to resume from"))
    return None


def read_point(folder: Path, model: torch.nn.Module, gen: torch.Generator) -> RestorePoint:
    """One checkpoint folder, checked against the model being trained, then loaded."""
    config = read_config(folder)
    if config.get("model") != model.config_dict():
        raise InputError(f"{folder / 'config.json'}: its model section is not this run's model "
                         f"(another preset or config?)")
    state = validate(TrainState, _read_state(folder / "state.json"), str(folder / "state.json"))
    if state.step != step_of(folder):
        raise InputError(f"{folder / 'state.json'}: step {state.step}, the folder is {folder.name}")
    params = {name: p for name, p in model.named_parameters()}
    _check_groups(folder / "state.json", state.optimizer_meta, params)
    weights = entries_of(model.state_dict())
    expected = {"model": weights, "ema": weights, "optimizer": _optimizer_entries(params),
                "rng": {"noise": TensorEntry("U8", tuple(gen.get_state().shape))}}
    tensors, _, raw = load_checkpoint(folder, tuple(expected), expected, subset=("optimizer",))
    for name in ("model", "ema"):
        bad = next((k for k, v in tensors[name].items() if v.is_floating_point() and not torch.isfinite(v).all()), None)
        if bad is not None:
            raise InputError(f"{folder / (name + '.safetensors')}: tensor {bad} holds NaN or inf values")
    optimizer = unflatten_optimizer(tensors["optimizer"], raw["optimizer_meta"])
    return RestorePoint(folder, tensors["model"], tensors["ema"], optimizer, tensors["rng"]["noise"],
                        state.step, state.epoch, state.batch_in_epoch)


def _read_state(path: Path):
    from dataengine.api import MAX_STATE_BYTES, read_json

    if not path.is_file():
        raise InputError(f"{path}: missing (a checkpoint holds its step and optimizer metadata there)")
    return read_json(path, MAX_STATE_BYTES)


def _check_groups(where: Path, meta: OptimizerMeta, params: dict) -> None:
    named = [n for g in meta.param_groups for n in g.params]
    if sorted(named) != sorted(n for n, p in params.items() if p.requires_grad):
        unknown = sorted(set(named) - set(params))[:3]
        raise InputError(f"{where}: optimizer_meta.param_groups name other parameters than the model's "
                         f"({len(named)} names for {len(params)} parameters"
                         + (f"; unknown: {unknown}" if unknown else "") + ")")
    unknown = sorted(set(meta.scalars) - set(params))[:3]
    if unknown:
        raise InputError(f"{where}: optimizer_meta.scalars names unknown parameters {unknown}")


def _optimizer_entries(params: dict) -> dict[str, TensorEntry]:
    """AdamW's per-parameter tensors: moments shaped as the parameter, the step a float scalar."""
    out = {}
    for name, p in params.items():
        for field in OPTIMIZER_FIELDS:
            out[f"{name}.{field}"] = TensorEntry("F32", () if field == "step" else tuple(p.shape))
    return out
