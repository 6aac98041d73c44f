"""Back-projected, coloured point clouds in world coordinates (subsampled to stay small)."""

from __future__ import annotations

import math

import numpy as np

from .. import geometry

MAX_POINTS = 20000  # per camera and frame: enough to see the scene, small enough for long clips


def world_points(z: np.ndarray, rgb: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray,
                 max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """(points [N,3] float32 world, colours [N,3] uint8) of one frame's valid pixels.

    Pixels are taken on a regular grid (every s-th row and column) rather than at random, so
    the cloud is deterministic and keeps the image's structure.
    """
    H, W = z.shape
    s = max(1, math.ceil(math.sqrt(H * W / max_points)))
    P = geometry.backproject(z, K)[::s, ::s]
    keep = z[::s, ::s] > 0
    pts = geometry.transform_points(T_world_cam, P[keep])
    return pts.astype(np.float32), rgb[::s, ::s][keep]
