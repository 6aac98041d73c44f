"""What a policy model's file builds on (LeRobot's configuration/modeling split): `PolicyConfig`,
the typed config of one model (its fields, defaults, bounds and size presets; `build()` makes the
module), and `PolicyModule`, the torch module with the trainer's hooks as no-ops.

A config's size fields (`Sized`) default to None, "the preset's"; the run folder's config.json
stores only the fields that were set (`stored()`), so a run rebuilds the same module. Fields made
with `Flag` become `world-model policy train` options (train_cli.py): a bool defaulting to True is
`--no-NAME`, one defaulting to False `--NAME`, anything else `--NAME VALUE`; every field can also be
given as `--set NAME=VALUE`.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar

import numpy as np
from pydantic import Field, field_validator
from torch import nn

from dataengine.api import Finite, SafeName, Strict

Size = Annotated[int, Field(ge=1, le=4096)]          # a width, channel count or hidden size
SizeList = Annotated[list[Size], Field(min_length=1, max_length=8)]


def Flag(default: Any, help: str, **bounds):
    """A config field that is also a `policy train` option (train_cli.py)."""
    return Field(default, description=help, json_schema_extra={"flag": True}, **bounds)


def Sized(help: str, flag: bool = False, **bounds):
    """A size field: None takes the preset's value (`PolicyConfig.sizes`); `flag`: also an option."""
    return Field(None, description=help, json_schema_extra={"flag": flag}, **bounds)


class PolicyConfig(Strict):
    """The fields every policy model here has. A model's config subclasses it with `model` narrowed
    to its registry name (`model: Literal["my_model"] = "my_model"`), its `presets` and its fields,
    and implements `build`."""
    presets: ClassVar[dict[str, dict[str, Any]]] = {"tiny": {}, "cpu": {}, "paper": {}}

    model: str
    preset: str = Field("cpu", description="size preset: the values of the size fields left unset")
    camera: SafeName = Field("front", description="the camera whose images the model reads (--cameras' first)")
    noise: float = Finite(0.2, ge=0, le=10, description="relative Gaussian noise in training (the paper's 20 %)")
    proprio: bool = Flag(True, "the robot's current gripper state (proprioception) joins the features "
                               "(--no-proprio: the gripper bit from the images or points alone, the paper's "
                               "models as written)")

    @field_validator("preset")
    @classmethod
    def _known_preset(cls, value: str) -> str:
        if value not in cls.presets:
            raise ValueError(f"preset {value!r} unknown for {cls.name()}; known: {', '.join(cls.presets)}")
        return value

    @classmethod
    def name(cls) -> str:
        """The registry name (`--model`): the default of the narrowed `model` field."""
        return str(cls.model_fields["model"].default)

    def sizes(self) -> dict[str, Any]:
        """The preset's size fields, each replaced by this config's value where set."""
        preset = self.presets[self.preset]
        return {k: preset[k] if getattr(self, k) is None else getattr(self, k) for k in preset}

    def stored(self) -> dict[str, Any]:
        """What config.json's `policy` section holds: the model's name and the fields that were set."""
        return {"model": self.model, **self.model_dump(mode="json", exclude_unset=True)}

    def display_name(self) -> str:
        """The model's name as tables show it: the model, what `variant` adds, `/no-proprio`."""
        return self.name() + self.variant() + ("" if self.proprio else "/no-proprio")

    def variant(self) -> str:
        """Options that change what the model is, as a name suffix (pointnet_id's `/global`, ...)."""
        return ""

    def check_trainable(self) -> None:
        """InputError for a combination a new run refuses although older configs may hold it."""

    def build(self) -> nn.Module:
        raise NotImplementedError(f"{type(self).__name__}.build: a policy config builds its model")


class PolicyModule(nn.Module):
    """A policy model's torch module with the trainer's hooks (protocol.PolicyModel) as no-ops; a
    model subclasses it, sets `needs_future`, and implements `inputs` and `forward`."""
    needs_future: ClassVar[bool] = True
    draws: int = 1             # input draws averaged per action when acting (run_folder.LoadedPolicy.act)

    def set_position_normalisation(self, mean: np.ndarray, spread: np.ndarray) -> None:
        """The action codec's position normalisation, before training (models that output world positions)."""

    def prepare(self, pairs: list, progress: bool = False) -> None:
        """Per-pair caches built once before training."""
