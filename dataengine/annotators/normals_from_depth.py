"""Normals from metric depth and intrinsics (geometry.depth_to_normals)."""

from __future__ import annotations

from typing import Literal

import numpy as np

from .. import __version__
from ..episode import Episode
from ..geometry import depth_to_normals
from .base import AnnotatorParams


class NormalsFromDepth:
    class Params(AnnotatorParams):
        # "missing": only cameras without normals; "always": replace what the source gave.
        overwrite: Literal["missing", "always"] = "missing"

    def __init__(self, params: "NormalsFromDepth.Params"):
        self.params = params

    def identity(self) -> dict:
        return {"name": "normals_from_depth", "version": __version__,
                "weights": None, "params": self.params.model_dump()}

    def annotate(self, episode: Episode) -> Episode:
        for cam in episode.cameras:
            if cam.depth is None or (cam.normal is not None and self.params.overwrite == "missing"):
                continue
            if cam.depth_kind != "metric":
                raise ValueError(f"episode {episode.episode_id!r} camera {cam.name!r}: "
                                 f"normals_from_depth needs metric depth, got {cam.depth_kind!r}")
            cam.normal = np.stack([depth_to_normals(d, cam.K) for d in cam.depth])
            cam.provenance["normal"] = self.identity()
        return episode
