"""Colosseum-style scene randomisation: each factor switched on/off and ranged in the recipe.

Sampling happens once per episode attempt from the attempt's generator, so the same seed gives the
same scene. With a factor off, its nominal value is used (and no random number is drawn for it, so
turning one factor off does not change the others... except through draw order, which we keep fixed by
always drawing and then discarding).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import Field, model_validator

from ..base import SourceParams
from .assets import NUM_TEXTURES

Pair = tuple[float, float]


class Randomization(SourceParams):
    enabled: bool = True                   # master switch: off = the nominal scene
    table_colour: bool = True
    table_texture: bool = True
    floor_colour: bool = True
    floor_texture: bool = True
    background: bool = True                # random wall colours/textures (walls are always there)
    light: bool = True                     # direction and colour
    light_elevation_deg: Pair = (35.0, 85.0)
    light_colour_jitter: float = Field(0.25, ge=0.0, le=1.0)
    camera_jitter: bool = True
    camera_jitter_m: float = Field(0.015, ge=0.0, le=0.2)     # std of the eye position, metres
    camera_jitter_deg: float = Field(1.5, ge=0.0, le=20.0)    # std of the rotation, degrees
    object_colour: bool = True
    object_size: bool = True
    object_scale: Pair = (0.9, 1.1)        # multiplies task object sizes
    distractors: bool = True
    num_distractors: tuple[int, int] = (0, 2)

    @model_validator(mode="after")
    def _ranges(self):
        for name in ("light_elevation_deg", "object_scale", "num_distractors"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name}: low {lo} > high {hi}")
        if not (0 <= self.light_elevation_deg[0] and self.light_elevation_deg[1] <= 90):
            raise ValueError("light_elevation_deg must lie in [0, 90]")
        if not (0.5 <= self.object_scale[0] and self.object_scale[1] <= 1.5):
            raise ValueError("object_scale must lie in [0.5, 1.5]")
        if not (0 <= self.num_distractors[0] and self.num_distractors[1] <= 6):
            raise ValueError("num_distractors must lie in [0, 6]")
        return self


@dataclass
class Appearance:
    table_rgba: tuple
    table_texture: int | None
    floor_rgba: tuple
    floor_texture: int | None
    wall_rgba: tuple
    wall_texture: int | None
    light_direction: tuple
    light_colour: tuple


NOMINAL = Appearance(table_rgba=(0.72, 0.6, 0.45, 1), table_texture=None,
                     floor_rgba=(0.45, 0.45, 0.48, 1), floor_texture=None,
                     wall_rgba=(0.85, 0.87, 0.9, 1), wall_texture=None,
                     light_direction=(0.4, 0.3, 0.85), light_colour=(1.0, 1.0, 1.0))


def _on(r: Randomization, flag: str) -> bool:
    return r.enabled and getattr(r, flag)


def sample_appearance(rng: np.random.Generator, r: Randomization) -> Appearance:
    """Draw every factor (fixed draw order), keep the ones switched on."""
    rgba = lambda: (*rng.uniform(0.2, 0.95, 3), 1.0)  # noqa: E731
    tex = lambda: int(rng.integers(NUM_TEXTURES)) if rng.random() < 0.7 else None  # noqa: E731
    drawn = {"table_rgba": rgba(), "table_texture": tex(), "floor_rgba": rgba(),
             "floor_texture": tex(), "wall_rgba": rgba(), "wall_texture": tex()}
    elev = np.deg2rad(rng.uniform(*r.light_elevation_deg))
    azim = rng.uniform(0, 2 * np.pi)
    direction = (np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev))
    colour = tuple(np.clip(1 - rng.uniform(0, r.light_colour_jitter, 3), 0, 1))
    out = Appearance(**vars(NOMINAL))
    for key, flag in (("table_rgba", "table_colour"), ("table_texture", "table_texture"),
                      ("floor_rgba", "floor_colour"), ("floor_texture", "floor_texture"),
                      ("wall_rgba", "background"), ("wall_texture", "background")):
        if _on(r, flag):
            setattr(out, key, drawn[key])
    if _on(r, "light"):
        out.light_direction, out.light_colour = tuple(direction), colour
    return out


def object_scale(rng: np.random.Generator, r: Randomization) -> float:
    s = float(rng.uniform(*r.object_scale))
    return s if _on(r, "object_size") else 1.0


def object_rgba(rng: np.random.Generator, r: Randomization, nominal) -> tuple:
    c = (*rng.uniform(0.1, 0.95, 3), 1.0)
    return c if _on(r, "object_colour") else tuple(nominal)


def num_distractors(rng: np.random.Generator, r: Randomization) -> int:
    n = int(rng.integers(r.num_distractors[0], r.num_distractors[1] + 1))
    return n if _on(r, "distractors") else 0
