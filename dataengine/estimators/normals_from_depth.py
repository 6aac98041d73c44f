"""Normals from metric depth and intrinsics (dataengine.geometry.depth_to_normals, per frame)."""

from __future__ import annotations

import numpy as np

from .. import __version__
from ..geometry import depth_to_normals
from .base import EstimatorParams, MissingInput, NormalResult


class NormalsFromMetricDepth:
    class Params(EstimatorParams):
        pass

    inputs = ("depth", "K")
    cache_by_default = False

    def __init__(self, params: "NormalsFromMetricDepth.Params"):
        self.params = params

    def identity(self) -> dict:
        return {"name": "from_depth", "version": __version__, "weights": None,
                "params": {"operator": "central differences of back-projected points"}}

    def estimate(self, clip) -> NormalResult:
        if clip.depth is None or clip.depth_kind != "metric":
            got = "no depth" if clip.depth is None else f"{clip.depth_kind} depth"
            raise MissingInput(f"camera {clip.name!r}: normals from depth need metric depth "
                               f"and intrinsics, got {got}")
        normal = np.stack([depth_to_normals(d, clip.K) for d in clip.depth])
        return NormalResult(normal, np.linalg.norm(normal, axis=-1) > 0.5)
