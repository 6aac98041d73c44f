"""A test plug-in depth estimator of a chosen kind that passes no valid mask, with exact zeros in
its first column (the nearest relative value; no measurement for metric depth)."""

import numpy as np

from dataengine.estimators import DepthResult, EstimatorParams


class KindDepth:
    class Params(EstimatorParams):
        kind: str = "relative"

    inputs = ("rgb",)
    cache_by_default = False

    def __init__(self, params):
        self.params = params

    def identity(self):
        return {"name": "kind_depth", "version": "1", "weights": None, "params": self.params.model_dump()}

    def estimate(self, clip):
        T, H, W = clip.rgb.shape[:3]
        ramp = np.tile(np.linspace(0, 1, W, dtype=np.float32)[None, None], (T, H, 1))
        return DepthResult(ramp, self.params.kind)
