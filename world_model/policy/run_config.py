"""A policy run's checkpoint config.json (what `policy train` writes: train_cli.py's `train_one`),
typed and bounded before `load_policy` builds anything (dataengine/models/typed_config.py). Its
`policy` section is the model's own config class (base.PolicyConfig, picked by `model` from
protocol.REGISTRY): the fields of another model are refused.

Bounds: every size a model takes (its config's fields: points, widths, channels, ...) and the rendered image
(MAX_SIDE pixels a side), so that no run folder asks for more than MAX_PARAMETERS weights (counted
on the meta device) or a render past 1024x1024; camera and task names are plain names (no `/`,
`..`), each camera one the PyBullet scenes have. `RUN_KIND`: how world_model/common/run_folder.py
opens such a run.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Annotated

from pydantic import Field, create_model

from dataengine.api import Finite, InputError, SafeName, Strict, TensorEntry, entries_of, validate
from world_model.common.run_folder import RunKind, register

from .base import PolicyConfig
from .protocol import config_class, without_nulls

MAX_PARAMETERS = 500_000_000     # 2 GB in fp32; the paper-sized PointNet has under 10M
MAX_SIDE = 1024


class CodecSection(Strict):
    """actions.ActionCodec's fields."""
    mean: tuple[float, float, float]
    spread: tuple[Annotated[float, Finite(gt=0)], Annotated[float, Finite(gt=0)], Annotated[float, Finite(gt=0)]]
    half_turn_twins: bool = False
    yaw_ranges: dict[SafeName, tuple[float, float]] | None = None


class PredictedFuturesSection(Strict):
    """Where a run's predicted-future pairs came from (`policy train --predicted-futures WM_RUN`)."""
    world_model: Annotated[str, Field(max_length=1 << 16)]
    checkpoint: Annotated[str, Field(max_length=1 << 10)]
    sample_steps: int = Field(ge=1, le=10**6)
    pairs: int = Field(ge=0)


class TrainSection(Strict):
    steps: int = Field(ge=0, le=10**9)
    batch_size: int = Field(ge=1, le=1 << 20)
    lr: float = Finite(gt=0)
    pairs: int = Field(0, ge=0)
    lead_frames: int = Field(0, ge=0)
    toggle_lead_frames: int | None = Field(None, ge=0)
    cross_executions: bool = False
    episodes: int = Field(0, ge=0)
    predicted_futures: PredictedFuturesSection | None = None


class PolicyRunConfig(Strict):
    policy: PolicyConfig               # the model's own config class (typed_for: protocol.REGISTRY)
    codec: CodecSection
    cameras: list[SafeName] = Field(min_length=1, max_length=8)
    height: int = Field(ge=1, le=MAX_SIDE)
    width: int = Field(ge=1, le=MAX_SIDE)
    tasks: list[SafeName] = Field(default_factory=list, max_length=1000)
    data: Annotated[str, Field(max_length=1 << 16)] = ""
    seed: int = Field(0, ge=0, lt=2**63)
    train: TrainSection | None = None
    train_seeds: list[Annotated[int, Field(ge=0, lt=2**63)]] = Field(default_factory=list, max_length=1_000_000)


def parse_policy_config(config, where: Path | str) -> PolicyRunConfig:
    """config.json as typed sections, `policy` as its model's config (refusing the other models' fields)."""
    where = str(where)
    if isinstance(config, dict) and isinstance(config.get("policy"), dict):
        policy = without_nulls(config["policy"])
        config = {**config, "policy": policy}
        rc = validate(typed_for(config_class(policy, where, "policy.model")), config, where)
    else:                              # no policy section to pick a model by: the sections' own errors
        rc = validate(PolicyRunConfig, config, where)
    _check_cameras(rc, where)
    return rc


@cache
def typed_for(policy: type[PolicyConfig]) -> type[PolicyRunConfig]:
    """PolicyRunConfig with its `policy` section typed as `policy`, so errors name policy.FIELD."""
    return create_model(f"{policy.__name__}Run", __base__=PolicyRunConfig, policy=(policy, ...))


def _check_cameras(rc: PolicyRunConfig, where: str) -> None:
    try:
        from dataengine.api import CAMERA_NAMES
    except ImportError:           # no PyBullet here: the names are plain names, nothing renders them
        return
    unknown = [c for c in [*rc.cameras, rc.policy.camera] if c not in CAMERA_NAMES]
    if unknown:
        raise InputError(f"{where}: cameras: {unknown[0]!r} is not a camera of the PyBullet scenes "
                         f"({', '.join(CAMERA_NAMES)})")


def expected_tensors(policy: PolicyConfig, where: Path | str) -> dict[str, TensorEntry]:
    """The state dict of the model `policy` describes, from a build on the meta device."""
    import torch

    try:
        with torch.device("meta"):
            state = policy.build().state_dict()
    except ValueError as exc:          # a combination the model refuses (its own message)
        raise InputError(f"{where}: policy: {exc}") from None
    count = sum(v.numel() for v in state.values())
    if count > MAX_PARAMETERS:
        raise InputError(f"{where}: policy describes {count:,} weights, more than the {MAX_PARAMETERS:,} allowed")
    return entries_of(state)


def run_tensors(rc: PolicyRunConfig, where: Path | str) -> dict[str, TensorEntry]:
    return expected_tensors(rc.policy, where)


RUN_KIND = register(RunKind("policy", "policy", parse_policy_config, run_tensors,
                            "train one with `world-model policy train DATA --model ... --out RUN`"))
