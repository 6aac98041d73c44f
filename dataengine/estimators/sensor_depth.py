"""Sensor depth pass-through: the depth a source read from a depth camera, kept as metric depth.

It changes no values; it checks that the camera has metric depth and marks its provenance, so a
recipe can say "depth: sensor" and fail (or skip, with if_missing: skip) where there is none.
"""

from __future__ import annotations

from .. import __version__
from .base import DepthResult, EstimatorParams, MissingInput


class SensorDepth:
    class Params(EstimatorParams):
        pass

    inputs = ("depth",)
    cache_by_default = False
    passthrough = True   # runs on cameras that already have depth; keeps the source's provenance

    def __init__(self, params: "SensorDepth.Params"):
        self.params = params

    def identity(self) -> dict:
        return {"name": "sensor", "version": __version__, "weights": None, "params": {}}

    def estimate(self, clip) -> DepthResult:
        if clip.depth is None:
            raise MissingInput(f"camera {clip.name!r} has no sensor depth")
        if clip.depth_kind != "metric":
            raise MissingInput(f"camera {clip.name!r} has {clip.depth_kind} depth, not sensor "
                               f"(metric) depth")
        return DepthResult(clip.depth, "metric", clip.valid)
