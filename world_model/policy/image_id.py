"""The 2D inverse dynamics model of UniPi (Du et al. 2024; the paper's UniPi* baseline): the action
from the current and the next keyframe's RGB image of one camera and the instruction,
a_i = ID(rgb_i, rgb_{i+1}, instruction). The two frames are stacked as 6 channels, so the
convolutions see the change between them. Training adds relative Gaussian noise to both images.
With `proprio` (the default) the robot's current gripper state joins the features, as for the point
model."""

from __future__ import annotations

from typing import Literal

import numpy as np
import torch

from .actions import OUT_DIM
from .base import PolicyModule
from .image_bc import ImageBCConfig, images
from .image_encoder import ConvEncoder
from .mlp import mlp
from .states import State, gripper_closed_now
from .text import TEXT_DIM


class ImageIDConfig(ImageBCConfig):
    """`--model image_id`: Image-BC's fields and presets."""
    model: Literal["image_id"] = "image_id"

    def build(self) -> ImageID:
        return ImageID(camera=self.camera, **self.sizes(), noise=self.noise, proprio=self.proprio)


class ImageID(PolicyModule):
    needs_future = True

    def __init__(self, camera: str = "front", channels=(32, 64, 128, 128), features: int = 256,
                 hidden: int = 256, noise: float = 0.2, proprio: bool = True):
        super().__init__()
        self.camera, self.noise, self.proprio = camera, float(noise), bool(proprio)
        self.encoder = ConvEncoder(6, tuple(channels), features)
        self.head = mlp(features + TEXT_DIM + (1 if self.proprio else 0), hidden, OUT_DIM)

    def inputs(self, now: list[State], future: list[State], rng: np.random.Generator, train: bool) -> dict:
        noise = self.noise if train else 0.0
        out = {"pair": torch.cat([images(now, self.camera, rng, noise),
                                  images(future, self.camera, rng, noise)], dim=1)}
        if self.proprio:          # the robot's gripper state joins the features
            out["closed_now"] = torch.from_numpy(gripper_closed_now(now))
        return out

    def forward(self, inputs: dict, text: torch.Tensor) -> torch.Tensor:
        extra = [inputs["closed_now"]] if self.proprio else []
        return self.head(torch.cat([self.encoder(inputs["pair"]), text] + extra, dim=1))
