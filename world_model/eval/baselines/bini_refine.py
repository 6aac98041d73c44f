"""Point clouds through the project's 4D reconstruction (`--refine bini`): a prediction's aligned metric
depth and its normals go through world_model.reconstruct.reconstruct_clip (bilateral normal
integration with the paper's temporal consistency and regularisation terms, DIS flow on the
predicted RGB), and the refined depth is back-projected instead of the aligned depth."""

from __future__ import annotations

import time

import numpy as np


def refine_depth(rgb: np.ndarray, depth: np.ndarray, normal: np.ndarray, K: np.ndarray, poses: np.ndarray,
                 preset: str = "rlbench") -> tuple[np.ndarray, float]:
    """(refined metric depth [T,H,W] (0 = invalid), seconds). depth: metric, <= 0 where invalid;
    normal: OpenCV camera frame; pixels without a unit normal are left out."""
    from world_model.reconstruct import reconstruct_clip

    valid = (depth > 0) & (np.linalg.norm(normal, axis=-1) > 0.5)
    t0 = time.perf_counter()
    res = reconstruct_clip(rgb, np.where(valid, depth, 1.0), normal.astype(np.float64), K, poses,
                           depth_kind="metric", preset=preset, valid=valid, make_points=False)
    return np.where(valid, res.depth, 0.0), time.perf_counter() - t0
