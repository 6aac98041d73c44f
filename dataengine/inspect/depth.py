"""Depth for the viewer: metric depth as stored, relative depth made metric-like for a point cloud.

Relative (`relative`, [0, 1], 0 = near) and `disparity` depth have no metric scale. The point
cloud then uses the scale/shift stored with the depth (meta `depth.scale` / `depth.shift`, or the
depth estimator's provenance record for an Episode), else a documented default:
  relative:  z = scale * r + shift           default scale 1.5, shift 0.5 (r in [0,1] -> 0.5..2 m)
  disparity: z = 1 / (scale * d' + shift)    d' = d normalised to [0,1] over the clip,
                                             default scale 1.5, shift 0.5 (far 2 m .. near 0.5 m)
The recording says which was used (docs/inspect.md).
"""

from __future__ import annotations

import numpy as np

DEFAULT_ALIGNMENT = {"relative": (1.5, 0.5), "disparity": (1.5, 0.5)}


def viewer_depth(depth: np.ndarray, valid: np.ndarray | None, info: dict) -> tuple[np.ndarray, str]:
    """(z-depth in metres or metric-like units, 0 = invalid, [T,H,W] float32; a sentence on how)."""
    kind = info.get("kind", "metric")
    if kind == "metric":
        return depth.astype(np.float32), "metric depth as stored (metres)"
    valid = (np.isfinite(depth) & (depth > 0)) if valid is None else valid & np.isfinite(depth)
    stored = "scale" in info and "shift" in info
    scale, shift = (info["scale"], info["shift"]) if stored else DEFAULT_ALIGNMENT[kind]
    if kind == "relative":
        z = scale * depth + shift
    else:
        lo, hi = (float(depth[valid].min()), float(depth[valid].max())) if valid.any() else (0, 1)
        d = (depth - lo) / (hi - lo) if hi > lo else np.zeros_like(depth)
        with np.errstate(divide="ignore"):
            z = 1.0 / (scale * d + shift)
    z = np.where(valid & (z > 0), z, 0).astype(np.float32)
    how = "stored" if stored else "default (NOT metric: no scale/shift stored)"
    return z, f"{kind} depth, {how} scale {scale:g} shift {shift:g}"


def depth_png_meter(z: np.ndarray) -> float | None:
    """Units per metre for a 16-bit depth PNG of z (0.1 mm if it fits, else 1 mm; None: neither)."""
    top = float(z.max()) if z.size else 0.0
    for meter in (10000.0, 1000.0):
        if top * meter < 65535:
            return meter
    return None
