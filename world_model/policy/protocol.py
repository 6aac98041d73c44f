"""What every policy model is, and `make_policy(cfg)` that builds one from its config.

A policy model is a torch module with `needs_future` (whether it takes the next keyframe's state:
the inverse dynamics models do, Image-BC does not), `inputs(now, future, rng, train)` (states ->
tensors: point sampling, images, training noise) and `forward(inputs, text) -> [B, 11]`
(actions.py). The config names the model, a size preset and any overrides, and is what the run
folder's config.json stores, so a checkpoint rebuilds the same module.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import torch

from dataengine.api import InputError

from . import image_bc, image_id, pointnet
from .states import State

MODELS = {
    "pointnet_id": (pointnet.PointCloudID, pointnet.PRESETS),
    "image_bc": (image_bc.ImageBC, image_bc.PRESETS),
    "image_id": (image_id.ImageID, image_id.PRESETS),
}


class PolicyModel(Protocol):
    needs_future: bool

    def inputs(self, now: list[State], future: list[State] | None, rng: np.random.Generator,
               train: bool) -> dict: ...

    def __call__(self, inputs: dict, text: torch.Tensor) -> torch.Tensor: ...


def model_kwargs(cfg: dict) -> dict:
    """The constructor arguments of cfg: the preset's, then cfg's own overrides (None = preset)."""
    name, preset = cfg.get("model"), cfg.get("preset", "cpu")
    if name not in MODELS:
        raise InputError(f"policy config: model {name!r} unknown; known: {', '.join(MODELS)}")
    cls, presets = MODELS[name]
    if preset not in presets:
        raise InputError(f"policy config: preset {preset!r} unknown for {name}; known: {', '.join(presets)}")
    kwargs = dict(presets[preset])
    names = cls.__init__.__code__.co_varnames[1:cls.__init__.__code__.co_argcount]
    kwargs.update({k: v for k, v in cfg.items() if k in names and v is not None})
    return kwargs


def policy_name(cfg: dict) -> str:
    """The model's name as tables show it: the model, plus any option that changes what it is
    (pointnet_id with the paper's pooled-feature head and no change feature: `pointnet_id/global/no-change`,
    with the hand's vote: `pointnet_id/anchor`;
    any model without proprioception: `.../no-proprio`)."""
    name = str(cfg.get("model"))
    if name == "pointnet_id":
        kwargs = model_kwargs(cfg)
        name += "/global" if kwargs.get("head") == "global" else ""
        name += "/no-change" if kwargs.get("change") is False else ""
        name += "/anchor" if kwargs.get("anchor") and kwargs.get("head", "vote") == "vote" else ""
    name += "/no-proprio" if model_kwargs(cfg).get("proprio") is False else ""
    return name


def make_policy(cfg: dict) -> PolicyModel:
    """The model that cfg describes ({"model": "pointnet_id", "preset": "cpu", "points": 2048, ...})."""
    kwargs = model_kwargs(cfg)           # checks the names first
    return MODELS[cfg["model"]][0](**kwargs)
