"""Relative depth to metric depth (what normal integration on log-depth needs).

Generative models and affine-invariant estimators give depth only up to an affine map:
- "relative": depth in [0, 1], 0 = near (TesserAct's generated channel is 1 - this);
- "disparity": affine-invariant inverse depth, larger = nearer (Depth Anything and the like).
Either a metric reference fixes the map (least-squares scale/shift fit on the pixels where the
reference is known: in depth for "relative", in inverse depth for "disparity"), or the scene's
near/far planes do (relative 0 -> near, 1 -> far; disparity normalised to [0, 1], 1 -> near).
"""

from __future__ import annotations

import numpy as np

from world_model.common.metrics import align_scale_shift


def relative_to_metric(rel: np.ndarray, near: float, far: float) -> np.ndarray:
    """Affine map of relative depth [0, 1] (0 = near) onto [near, far] metres."""
    if not 0 < near < far:
        raise ValueError(f"need 0 < near < far, got near={near}, far={far}")
    return near + np.clip(rel, 0.0, 1.0) * (far - near)


def unit_disparity(disp: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Disparity normalised by its min/max over the valid pixels to [0, 1] (1 = near; clipped
    outside them: invalid pixels often hold 0, which is not the scene's far end)."""
    vals = disp[valid] if valid is not None and valid.any() else disp
    lo, hi = float(np.min(vals)), float(np.max(vals))
    return np.clip((disp - lo) / max(hi - lo, 1e-12), 0.0, 1.0)


def disparity_to_metric(disp: np.ndarray, near: float, far: float, valid: np.ndarray | None = None) -> np.ndarray:
    """Disparity normalised (unit_disparity) to [0, 1] (1 = near), mapped to inverse depth."""
    if not 0 < near < far:
        raise ValueError(f"need 0 < near < far, got near={near}, far={far}")
    t = unit_disparity(disp, valid)
    return 1.0 / (1.0 / far + t * (1.0 / near - 1.0 / far))


def fit_to_reference(depth: np.ndarray, kind: str, reference: np.ndarray,
                     mask: np.ndarray | None = None, min_depth: float = 1e-3) -> np.ndarray:
    """Metric depth from relative/disparity depth by a scale/shift fit to a metric reference
    (0 where unknown); depths are clipped at min_depth so that log-depth stays finite."""
    known = reference > 0 if mask is None else (reference > 0) & mask
    if kind == "relative":
        s, t = align_scale_shift(depth, reference, known)
        return np.maximum(s * depth + t, min_depth)
    if kind == "disparity":
        inv = np.where(reference > 0, 1.0 / np.maximum(reference, 1e-12), 0.0)
        s, t = align_scale_shift(depth, inv, known)
        return 1.0 / np.maximum(s * depth + t, 1.0 / 1e3)
    raise ValueError(f"kind must be 'relative' or 'disparity', got {kind!r}")


def to_metric(depth: np.ndarray, kind: str, near: float | None = None, far: float | None = None,
              reference: np.ndarray | None = None, valid: np.ndarray | None = None) -> np.ndarray:
    """Dispatch on depth kind ("metric" passes through); a reference wins over near/far. valid: the
    pixels whose disparity sets its range."""
    if kind == "metric":
        return depth.astype(np.float64)
    if reference is not None:
        return fit_to_reference(depth, kind, reference)
    if near is None or far is None:
        raise ValueError(f"{kind} depth needs near/far or a metric reference to become metric")
    if kind == "relative":
        return relative_to_metric(depth, near, far)
    if kind == "disparity":
        return disparity_to_metric(depth, near, far, valid)
    raise ValueError(f"unknown depth kind {kind!r}")
