"""Image-BC (Jang et al. 2022, the paper's first baseline): behaviour cloning from one camera's
RGB image and the instruction to the 7-DoF action; no future state. Training adds the paper's
relative Gaussian noise to the image. With `proprio` (the default) the robot's current gripper state
joins the image features, as for the inverse dynamics models."""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np
import torch
from pydantic import Field

from .actions import OUT_DIM
from .base import PolicyConfig, PolicyModule, Size, Sized, SizeList
from .image_encoder import ConvEncoder
from .mlp import mlp
from .states import State, gripper_closed_now, relative_noise
from .text import TEXT_DIM


class ImageBCConfig(PolicyConfig):
    """`--model image_bc`; `image_id`'s config is the same but for its name (image_id.py)."""
    presets: ClassVar[dict[str, dict[str, Any]]] = {   # conv channels, image features, MLP width
        "tiny": dict(channels=(16, 32, 64, 64), features=128, hidden=128),
        "cpu": dict(channels=(32, 64, 128, 128), features=256, hidden=256),
        "paper": dict(channels=(64, 128, 256, 256), features=512, hidden=512),
    }

    model: Literal["image_bc"] = "image_bc"
    channels: SizeList | None = Sized("the conv encoder's channels")
    features: Size | None = Sized("the image feature's width")
    hidden: Size | None = Sized("the MLP head's hidden width")
    points: int | None = Field(None, ge=1, le=65536, description="not read: `policy train` stored --points "
                                                                 "for every model before configs were typed")

    def build(self) -> ImageBC:
        return ImageBC(camera=self.camera, **self.sizes(), noise=self.noise, proprio=self.proprio)


def images(states: list[State], camera: str, rng, noise: float) -> torch.Tensor:
    """[B, 3, H, W] of one camera, with relative noise when `noise` > 0 (training)."""
    return torch.from_numpy(np.stack([relative_noise(s.image(camera), noise, rng) for s in states]))


class ImageBC(PolicyModule):
    needs_future = False

    def __init__(self, camera: str = "front", channels=(32, 64, 128, 128), features: int = 256,
                 hidden: int = 256, noise: float = 0.2, proprio: bool = True):
        super().__init__()
        self.camera, self.noise, self.proprio = camera, float(noise), bool(proprio)
        self.encoder = ConvEncoder(3, tuple(channels), features)
        self.head = mlp(features + TEXT_DIM + (1 if self.proprio else 0), hidden, OUT_DIM)

    def inputs(self, now: list[State], future, rng: np.random.Generator, train: bool) -> dict:
        out = {"now": images(now, self.camera, rng, self.noise if train else 0.0)}
        if self.proprio:          # the robot's gripper state joins the features
            out["closed_now"] = torch.from_numpy(gripper_closed_now(now))
        return out

    def forward(self, inputs: dict, text: torch.Tensor) -> torch.Tensor:
        extra = [inputs["closed_now"]] if self.proprio else []
        return self.head(torch.cat([self.encoder(inputs["now"]), text] + extra, dim=1))
