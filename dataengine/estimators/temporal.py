"""Temporal consistency for affine-invariant depth: per-frame (or per-window) predictions each
have their own unknown scale and shift; aligning them over the frames they share turns them into
one consistent clip (the idea behind RollingDepth's window alignment, here by least squares).

`align_windows` takes predictions of overlapping windows of frames; a per-frame model is the
special case of windows of one frame, aligned to the previous frame (neighbouring frames of a
robot video mostly see the same surfaces). Robust: each fit is repeated on the pixels whose
residual is below the 80th percentile, so moving objects weigh less.
"""

from __future__ import annotations

import numpy as np


def fit_scale_shift(pred: np.ndarray, ref: np.ndarray, mask: np.ndarray | None = None,
                    trim: float = 0.8) -> tuple[float, float]:
    """(s, t) minimising |s * pred + t - ref|^2 over mask, refit on the best `trim` fraction."""
    m = np.isfinite(pred) & np.isfinite(ref) if mask is None else mask & np.isfinite(pred) & np.isfinite(ref)
    x, y = pred[m].astype(np.float64), ref[m].astype(np.float64)
    if x.size < 2 or np.ptp(x) == 0:
        return 1.0, float(np.mean(y - x)) if x.size else 0.0
    s, t = _lstsq(x, y)
    r = np.abs(s * x + t - y)
    keep = r <= np.quantile(r, trim)
    if keep.sum() >= 2 and np.ptp(x[keep]) > 0:
        s, t = _lstsq(x[keep], y[keep])
    return s, t


def _lstsq(x, y):
    A = np.stack([x, np.ones_like(x)], 1)
    (s, t), *_ = np.linalg.lstsq(A, y, rcond=None)
    return float(s), float(t)


def align_windows(windows: list[tuple[int, np.ndarray]], num_frames: int) -> np.ndarray:
    """[T,H,W] from windows (start frame, prediction [w,H,W]) covering every frame in order;
    each window is fitted to the frames already placed (its overlap), or to the previous frame
    when it has no overlap; overlapping frames are averaged."""
    acc, count = None, np.zeros(num_frames)
    for start, pred in windows:
        pred = pred.astype(np.float64)
        if acc is None:
            acc = np.zeros((num_frames, *pred.shape[1:]))
            s, t = 1.0, 0.0
        else:
            frames = [i for i in range(start, start + len(pred)) if count[i] > 0]
            if frames:
                ref = np.stack([acc[i] / count[i] for i in frames])
                s, t = fit_scale_shift(pred[[i - start for i in frames]], ref)
            else:
                prev = start - 1
                s, t = fit_scale_shift(pred[0], acc[prev] / count[prev])
        for k in range(len(pred)):
            acc[start + k] += s * pred[k] + t
            count[start + k] += 1
    if acc is None or (count == 0).any():
        raise ValueError(f"align_windows: windows do not cover all {num_frames} frames")
    return (acc / count[:, None, None]).astype(np.float32)


def normalise_clip(depth: np.ndarray, lo_q: float = 0.0, hi_q: float = 1.0) -> np.ndarray:
    """Map a clip to [0, 1] with one affine map for all frames (keeps frames consistent)."""
    lo, hi = np.quantile(depth, lo_q), np.quantile(depth, hi_q)
    return np.clip((depth - lo) / max(hi - lo, 1e-12), 0, 1).astype(np.float32)
