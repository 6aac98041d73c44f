"""Dense optical flow with OpenCV (DIS and Farneback), forward and backward, with a
forward-backward consistency mask.

Flow is computed on greyscale frames. The mask follows Sundaram et al. (ECCV 2010) as used by
UnFlow: the forward flow at x is consistent when |f(x) + b(x + f(x))|^2 < alpha (|f|^2 + |b|^2)
+ beta, where b is the next frame's backward flow sampled at the flow's target; targets outside
the image are inconsistent. The last frame has no forward flow (zero, inconsistent).
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np
from pydantic import Field

from .base import EstimatorParams, FlowResult


class _OpenCVFlow:
    class Params(EstimatorParams):
        backward: bool = Field(True, description="also compute backward flow and the fb mask")
        fb_alpha: float = Field(0.01, ge=0)
        fb_beta: float = Field(0.5, ge=0, description="pixels^2")

    inputs = ("rgb",)
    cache_by_default = False
    name = "opencv"

    def __init__(self, params):
        self.params = params

    def identity(self) -> dict:
        return {"name": self.name, "version": cv2.__version__, "weights": None,
                "params": self.params.model_dump(mode="json")}

    def pair_flow(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def estimate(self, clip) -> FlowResult:
        grey = [cv2.cvtColor(f, cv2.COLOR_RGB2GRAY) for f in clip.rgb]
        T, H, W = clip.rgb.shape[:3]
        fwd = np.zeros((T, H, W, 2), np.float32)
        for t in range(T - 1):
            fwd[t] = self.pair_flow(grey[t], grey[t + 1])
        if not self.params.backward:
            return FlowResult(fwd)
        bwd = np.zeros_like(fwd)
        for t in range(1, T):
            bwd[t] = self.pair_flow(grey[t], grey[t - 1])
        valid = np.zeros((T, H, W), bool)
        for t in range(T - 1):
            valid[t] = consistency_mask(fwd[t], bwd[t + 1], self.params.fb_alpha, self.params.fb_beta)
        return FlowResult(fwd, bwd, valid)


class DISFlow(_OpenCVFlow):
    class Params(_OpenCVFlow.Params):
        preset: Literal["ultrafast", "fast", "medium"] = "medium"

    name = "opencv_dis"
    _PRESETS = {"ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
                "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST, "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}

    def pair_flow(self, a, b):
        # Created per call: the DIS object is not picklable and small images make it cheap.
        dis = cv2.DISOpticalFlow_create(self._PRESETS[self.params.preset])
        return dis.calc(a, b, None)


class FarnebackFlow(_OpenCVFlow):
    class Params(_OpenCVFlow.Params):
        pyr_scale: float = Field(0.5, gt=0, lt=1)
        levels: int = Field(3, ge=1)
        winsize: int = Field(15, ge=3)
        iterations: int = Field(3, ge=1)
        poly_n: int = Field(5, ge=3)
        poly_sigma: float = Field(1.2, gt=0)

    name = "opencv_farneback"

    def pair_flow(self, a, b):
        p = self.params
        return cv2.calcOpticalFlowFarneback(a, b, None, p.pyr_scale, p.levels, p.winsize,
                                            p.iterations, p.poly_n, p.poly_sigma, 0)


def consistency_mask(fwd: np.ndarray, bwd_next: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    """[H,W] bool: forward flow fwd (frame t -> t+1) agrees with bwd_next (frame t+1 -> t)."""
    H, W = fwd.shape[:2]
    u, v = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
    tx, ty = u + fwd[..., 0], v + fwd[..., 1]
    inside = (tx >= 0) & (tx <= W - 1) & (ty >= 0) & (ty <= H - 1)
    b = cv2.remap(bwd_next, tx, ty, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    err = np.sum((fwd + b) ** 2, axis=-1)
    bound = alpha * (np.sum(fwd ** 2, -1) + np.sum(b ** 2, -1)) + beta
    return inside & (err < bound)
