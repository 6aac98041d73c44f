"""Depth and normals estimated after the fact from a predicted RGB video (the paper's "video diffusion
+ post-hoc estimation" rows): per modality, a learned estimator from a local weights folder when the
user gives one (`--depth-weights`: a Depth Anything / transformers depth folder, or a Marigold depth
pipeline folder; `--normal-weights`: a Marigold normals pipeline folder; loaded by
dataengine.estimators, never downloaded), otherwise the offline stand-in (frame_estimator.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dataengine.api import InputError


def _learned(family: str, folder: str, device: str):
    from dataengine.api import make_estimator

    root = Path(folder)
    if not root.is_dir():
        raise InputError(f"--{'depth' if family == 'depth' else 'normal'}-weights {folder}: no such folder")
    # A diffusers pipeline folder has model_index.json (Marigold); a transformers one config.json.
    name = "marigold" if (root / "model_index.json").is_file() or family == "normals" else "depth_anything"
    return make_estimator(family, name, {"weights": str(root), "device": device})


class PosthocEstimators:
    def __init__(self, standin: Path | None = None, depth_weights: str | None = None,
                 normal_weights: str | None = None, device: str = "cpu"):
        from .frame_estimator import FrameEstimator

        if standin is None and (depth_weights is None or normal_weights is None):
            raise InputError("the RGB-only baseline needs depth and normal estimators: give --depth-weights and "
                             "--normal-weights folders, or a trained frame-estimator folder (--estimator)")
        self.standin = FrameEstimator(standin) if standin is not None else None
        self.depth = _learned("depth", depth_weights, device) if depth_weights else None
        self.normals = _learned("normals", normal_weights, device) if normal_weights else None

    def describe(self) -> dict:
        """Which estimator gave each modality (stored in the evaluation's JSON)."""
        side = lambda est: est.identity() if est is not None else self.standin.identity  # noqa: E731
        return {"depth": side(self.depth), "normal": side(self.normals)}

    def estimate(self, rgb: np.ndarray, K: np.ndarray) -> dict:
        """{"depth" [T,H,W], "depth_kind" (relative | disparity | metric), "normal" [T,H,W,3]} for
        uint8 frames [T,H,W,3] (OpenCV camera-frame normals)."""
        out = self.standin.estimate(rgb, K) if self.standin is not None else {}
        clip = _clip(rgb, K)
        if self.depth is not None:
            res = self.depth.estimate(clip)
            out["depth"], out["depth_kind"] = res.depth.astype(np.float64), res.kind
        if self.normals is not None:
            out["normal"] = self.normals.estimate(clip).normal
        return out


def _clip(rgb: np.ndarray, K: np.ndarray):
    from dataengine.api import CameraClip

    return CameraClip("predicted", np.ascontiguousarray(rgb), K.astype(np.float64),
                      np.tile(np.eye(4), (rgb.shape[0], 1, 1)))
