"""A frame-estimator run's checkpoint config.json (frame_estimator.py's `train_frame_estimator`),
typed and bounded before `FrameEstimator` builds anything (dataengine/models/typed_config.py).
`RUN_KIND`: how world_model/common/run_folder.py opens such a run."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from dataengine.api import Finite, Strict, TensorEntry, entries_of, validate
from world_model.common.run_folder import RunKind, register


class EstimatorSection(Strict):
    clip_frames: int = Field(ge=1, le=10_000)
    height: int = Field(ge=1, le=4096)
    width: int = Field(ge=1, le=4096)
    batch_size: int = Field(ge=1, le=1 << 20)
    channels: int = Field(ge=1, le=512)          # 512: 120M weights, 0.5 GB in fp32
    lr: float = Finite(gt=0)
    seed: int = Field(0, ge=0, lt=2**63)


class FrameEstimatorRunConfig(Strict):
    frame_estimator: EstimatorSection
    data: str = Field("", max_length=1 << 16)
    parameters: int = Field(0, ge=0)


def parse_estimator_config(config, where: Path | str) -> FrameEstimatorRunConfig:
    return validate(FrameEstimatorRunConfig, config, str(where))


def run_tensors(rc: FrameEstimatorRunConfig, where: Path | str) -> dict[str, TensorEntry]:
    """The tensors the described FrameNet holds, from a build on the meta device (no memory)."""
    import torch

    from .frame_net import FrameNet

    with torch.device("meta"):
        return entries_of(FrameNet(rc.frame_estimator.channels).state_dict())


RUN_KIND = register(RunKind("frame-estimator", "frame_estimator", parse_estimator_config, run_tensors,
                            "train_frame_estimator or benchmarks/table2.py writes one"))
