"""What every policy model is (`PolicyModel`), the registry of models by name, and
`make_policy(cfg)` that builds one from its typed config.

A policy model is a torch module with `needs_future` (whether it takes the next keyframe's state:
the inverse dynamics models do, Image-BC does not), `draws` (input draws averaged per action when
acting), `inputs(now, future, rng, train)` (states -> tensors: point sampling, images, training
noise), `forward(inputs, text) -> [B, 11]` (actions.py) and two hooks the trainer calls before the
first step. `base.PolicyModule` gives the hooks as no-ops; `base.PolicyConfig` is its config, which
`REGISTRY` maps from its name. A new model is a config class and a module registered with
`register(ConfigClass)`: `policy train --model NAME` and `load_policy` then know it, with no change
to the trainer or the CLI (docs/policy.md, "Adding a policy model").
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import torch

from dataengine.api import InputError, validate

from .base import PolicyConfig
from .image_bc import ImageBCConfig
from .image_id import ImageIDConfig
from .pointnet import PointNetIDConfig
from .states import State

REGISTRY: dict[str, type[PolicyConfig]] = {c.name(): c for c in (PointNetIDConfig, ImageBCConfig, ImageIDConfig)}


class PolicyModel(Protocol):
    needs_future: bool
    draws: int

    def inputs(self, now: list[State], future: list[State] | None, rng: np.random.Generator,
               train: bool) -> dict: ...

    def __call__(self, inputs: dict, text: torch.Tensor) -> torch.Tensor: ...

    def set_position_normalisation(self, mean: np.ndarray, spread: np.ndarray) -> None: ...

    def prepare(self, pairs: list, progress: bool) -> None: ...


def register(config: type[PolicyConfig]) -> type[PolicyConfig]:
    """Add a model by its config class (usable as a class decorator)."""
    REGISTRY[config.name()] = config
    return config


def config_class(data: Any, where: str, loc: str = "model") -> type[PolicyConfig]:
    """The config class that a policy section's `model` names; InputError naming `where` and `loc` if none."""
    name = data.get("model") if isinstance(data, dict) else None
    if name not in REGISTRY:
        raise InputError(f"{where}: {loc}: {name!r} is not a policy model (known: {', '.join(sorted(REGISTRY))})")
    return REGISTRY[name]


def policy_config(cfg: PolicyConfig | dict, where: str = "policy config") -> PolicyConfig:
    """cfg as its model's typed config: unknown fields and values out of bounds are an InputError
    naming `where` and the field. A null field is an unset one (the preset's or the default)."""
    if isinstance(cfg, PolicyConfig):
        return cfg
    data = without_nulls(cfg)
    return validate(config_class(data, where), data, where)


def without_nulls(data: Any) -> Any:
    """A policy section without its null fields: configs before typed ones read null as unset."""
    return {k: v for k, v in data.items() if v is not None} if isinstance(data, dict) else data


def policy_name(cfg: PolicyConfig | dict) -> str:
    """The model's name as tables show it (`pointnet_id/global/no-change`, `image_bc/no-proprio`, ...)."""
    return policy_config(cfg).display_name()


def make_policy(cfg: PolicyConfig | dict) -> PolicyModel:
    """The model that cfg describes ({"model": "pointnet_id", "preset": "cpu", "points": 2048, ...})."""
    return policy_config(cfg).build()
