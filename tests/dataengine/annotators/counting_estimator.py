"""A test plug-in depth estimator that counts its calls (to see cache hits), registered by
monkeypatching the registry like tests/dataengine/failing_source.py."""

import numpy as np

from dataengine.estimators import DepthResult, EstimatorParams

CALLS = {"n": 0}


class CountingDepth:
    class Params(EstimatorParams):
        scale: float = 1.0
        device: str = "cpu"

    inputs = ("rgb",)
    cache_by_default = True
    runtime_params = ("device",)

    def __init__(self, params):
        self.params = params

    def identity(self):
        return {"name": "counting", "version": "1", "weights": None,
                "params": self.params.model_dump()}

    def estimate(self, clip):
        CALLS["n"] += 1
        grey = clip.rgb.mean(axis=-1).astype(np.float32) / 255 * self.params.scale
        return DepthResult(grey, "relative")
