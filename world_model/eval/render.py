"""Point splatting with a z-buffer: world points seen from a camera (K, T_world_cam), the nearest
point winning each pixel. Pure NumPy; what Table 3 renders novel views with.

A point at camera-frame (x, y, z), z > near, lands on pixel (round(u), round(v)) with
u = fx x / z + cx, v = fy y / z + cy (integer pixel centres, OpenCV axes: docs/format.md). With
`radius` r > 0 it also covers the (2r + 1)^2 pixels around that one, at its own depth: points
reconstructed at one camera's resolution leave holes when seen closer or from an angle, and a
footprint of a pixel or two closes them without blurring (the nearest point still wins).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NEAR = 1e-3


@dataclass
class Rendered:
    rgb: np.ndarray      # [H, W, 3] uint8, `background` where nothing landed
    depth: np.ndarray    # [H, W] float64 z-depth of the winning point, 0 where nothing landed
    mask: np.ndarray     # [H, W] bool, a point landed


def splat(points: np.ndarray, colors: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray,
          height: int, width: int, radius: int = 0, background: int = 0) -> Rendered:
    """Render world points [N, 3] with colours [N, 3] uint8 into a height x width camera."""
    points, colors = np.asarray(points, np.float64), np.asarray(colors)
    _check(points, colors, K, T_world_cam, radius)
    T_cam_world = np.linalg.inv(T_world_cam)
    P = points @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    front = P[:, 2] > NEAR
    P, colors = P[front], colors[front]
    u = np.rint(K[0, 0] * P[:, 0] / P[:, 2] + K[0, 2]).astype(np.int64)
    v = np.rint(K[1, 1] * P[:, 1] / P[:, 2] + K[1, 2]).astype(np.int64)
    offsets = np.arange(-radius, radius + 1)
    du, dv = [a.ravel() for a in np.meshgrid(offsets, offsets)]
    u = (u[:, None] + du[None]).ravel()
    v = (v[:, None] + dv[None]).ravel()
    z = np.repeat(P[:, 2], len(du))
    src = np.repeat(np.arange(len(P)), len(du))
    inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
    pix, z, src = v[inside] * width + u[inside], z[inside], src[inside]
    # Nearest first within each pixel; the first entry of each pixel's run is the winner.
    order = np.lexsort((z, pix))
    pix, z, src = pix[order], z[order], src[order]
    first = np.ones(len(pix), bool)
    first[1:] = pix[1:] != pix[:-1]
    rgb = np.full((height * width, 3), background, np.uint8)
    depth = np.zeros(height * width)
    rgb[pix[first]] = colors[src[first]]
    depth[pix[first]] = z[first]
    mask = np.zeros(height * width, bool)
    mask[pix[first]] = True
    return Rendered(rgb.reshape(height, width, 3), depth.reshape(height, width), mask.reshape(height, width))


def _check(points, colors, K, T_world_cam, radius) -> None:
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must be [N, 3], got {points.shape}")
    if colors.shape != points.shape:
        raise ValueError(f"colors must be [N, 3] like points {points.shape}, got {colors.shape}")
    if np.shape(K) != (3, 3) or np.shape(T_world_cam) != (4, 4):
        raise ValueError(f"K must be [3, 3] and T_world_cam [4, 4], got {np.shape(K)} and {np.shape(T_world_cam)}")
    if radius < 0:
        raise ValueError(f"radius must be 0 or more, got {radius}")
