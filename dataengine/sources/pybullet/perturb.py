"""Perturbed scenes, Colosseum-style: one named randomisation factor pushed beyond its training range
while every other factor keeps the recipe's, so a model trained on the recipe's scenes can be scored
on scenes that differ in that one factor (`params.perturb`, the environments' `perturb=`).

The training ranges are the Randomization defaults (docs/pybullet.md); each factor here lies outside
them. Draws keep their order, so with camera_jitter, lighting or textures a perturbed scene is its
unperturbed twin (same seed) changed in that factor alone; more distractors or larger objects also
change the draws after them (placements, camera jitter, the instruction).
"""

from __future__ import annotations

from dataclasses import replace

from .assets import NUM_TEXTURES
from .randomization import Appearance, Randomization

# factor -> the Randomization fields it sets (its on/off flags included)
FACTORS: dict[str, dict] = {
    # 4x the training standard deviation (0.015 m, 1.5 deg)
    "camera_jitter": {"camera_jitter": True, "camera_jitter_m": 0.06, "camera_jitter_deg": 6.0},
    # light from 10-30 deg above the horizon (training 35-85) and up to 60 % colour cast (training 25 %)
    "lighting": {"light": True, "light_elevation_deg": (10.0, 30.0), "light_colour_jitter": 0.6},
    # patterns no training scene has (assets.texture_path: indices past the training set)
    "textures": {"table_texture": True, "floor_texture": True, "background": True},
    # 4-6 distractors (training 0-2)
    "distractors": {"distractors": True, "num_distractors": (4, 6)},
    # task objects 20-30 % larger (training +-10 %)
    "object_size": {"object_size": True, "object_scale": (1.2, 1.3)},
}
FLAGS = ("table_colour", "table_texture", "floor_colour", "floor_texture", "background", "light",
         "camera_jitter", "object_colour", "object_size", "distractors")


def perturbed_randomization(r: Randomization, factor: str | None) -> Randomization:
    """`r` with `factor` beyond its training range; `r` itself for None. With randomisation off
    (`enabled: false`) the perturbed scene is the nominal one plus that factor alone."""
    if factor is None:
        return r
    if factor not in FACTORS:
        raise ValueError(f"unknown perturbation {factor!r}; known: {', '.join(FACTORS)}")
    base = r.model_dump()
    if not r.enabled:
        base.update({flag: False for flag in FLAGS}, enabled=True)
    return Randomization.model_validate({**base, **FACTORS[factor]})


def heldout_textures(look: Appearance) -> Appearance:
    """The sampled textures moved to the held-out patterns (same draw, unseen pattern)."""
    shift = lambda t: None if t is None else NUM_TEXTURES + t  # noqa: E731
    return replace(look, table_texture=shift(look.table_texture), floor_texture=shift(look.floor_texture),
                   wall_texture=shift(look.wall_texture))

# the factor names, for the environments' and CLIs' choices (dataengine.api)
PERTURB_FACTORS: tuple[str, ...] = tuple(FACTORS)
