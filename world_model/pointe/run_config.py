"""A 4D Point-E run's checkpoint config.json (train.py's `train_pointe`), typed and bounded before
`PointESampler` builds anything (dataengine/models/typed_config.py): at most MAX_TOKENS point tokens
(frames x points; the paper's 4 x 8192), MAX_PARAMETERS weights, the text width MiniLM gives.
`RUN_KIND`: how world_model/common/run_folder.py opens such a run."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from dataengine.api import Finite, InputError, Strict, TensorEntry, entries_of, validate
from world_model.common.run_folder import RunKind, register

MAX_TOKENS = 32_768
MAX_PARAMETERS = 500_000_000
MINILM_DIM = 384


class ModelSection(Strict):
    frames: int = Field(ge=1, le=64)
    points: int = Field(ge=1, le=MAX_TOKENS)
    width: int = Field(ge=1, le=4096)
    layers: int = Field(ge=1, le=48)
    heads: int = Field(ge=1, le=64)
    text_dim: int = Field(MINILM_DIM, ge=MINILM_DIM, le=MINILM_DIM)   # the sampler's text is MiniLM's
    image_size: int = Field(ge=8, le=512)


class TrainSection(Strict):
    clip_frames: int = Field(ge=1, le=10_000)
    height: int = Field(ge=1, le=4096)
    width: int = Field(ge=1, le=4096)
    batch_size: int = Field(ge=1, le=1 << 20)
    lr: float = Finite(gt=0)
    warmup: int = Field(ge=0)
    grad_clip: float = Finite(gt=0)
    seed: int = Field(0, ge=0, lt=2**63)
    model: ModelSection


class NormaliserSection(Strict):
    centre: tuple[float, float, float]
    scale: float = Finite(gt=0)


class PointERunConfig(Strict):
    pointe: TrainSection
    normaliser: NormaliserSection
    data: str = Field("", max_length=1 << 16)
    parameters: int = Field(0, ge=0)


def parse_pointe_config(config, where: Path | str) -> PointERunConfig:
    rc = validate(PointERunConfig, config, str(where))
    m = rc.pointe.model
    if m.frames * m.points > MAX_TOKENS:
        raise InputError(f"{where}: pointe.model.frames x points = {m.frames * m.points} tokens, more than "
                         f"the {MAX_TOKENS} allowed")
    if m.width % m.heads or m.width % 2:
        raise InputError(f"{where}: pointe.model.width {m.width} is not an even multiple of heads {m.heads}")
    return rc


def expected_tensors(model_cfg, where: Path | str) -> dict[str, TensorEntry]:
    import torch

    from .model import PointE4D

    if 4 * model_cfg.layers * model_cfg.width ** 2 > MAX_PARAMETERS:
        raise InputError(f"{where}: pointe.model describes more than {MAX_PARAMETERS:,} weights")
    with torch.device("meta"):
        return entries_of(PointE4D(model_cfg).state_dict())


def model_config_of(rc: PointERunConfig):
    from .model import PointEConfig

    return PointEConfig(**rc.pointe.model.model_dump())


def run_tensors(rc: PointERunConfig, where: Path | str) -> dict[str, TensorEntry]:
    return expected_tensors(model_config_of(rc), where)


RUN_KIND = register(RunKind("4D Point-E", "pointe", parse_pointe_config, run_tensors,
                            "train one with benchmarks/table2.py or world_model.pointe.train.train_pointe"))
