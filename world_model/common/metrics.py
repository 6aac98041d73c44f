"""Depth, normal and point-cloud metrics for 4D reconstruction, as pure shape-checked functions,
and the project's one PSNR (torchmetrics' functional PSNR behind a shape check), which Table 2,
Table 3 and the moving-pixel scores all use.

Conventions: depth maps are [H,W] (or any matching shape) with 0 or NaN where invalid; normals are
[...,3] unit vectors (any convention, as long as prediction and ground truth share it).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def _valid(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """Pixels where both maps hold a positive finite depth (and the mask, if given, is set)."""
    if pred.shape != gt.shape:
        raise ValueError(f"pred and gt shapes differ: {pred.shape} vs {gt.shape}")
    ok = np.isfinite(pred) & np.isfinite(gt) & (gt > 0)
    if mask is not None:
        if mask.shape != gt.shape:
            raise ValueError(f"mask shape {mask.shape} does not match depth shape {gt.shape}")
        ok &= mask.astype(bool)
    return ok


def align_scale_shift(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None
                      ) -> tuple[float, float]:
    """Least-squares (s, t) minimising sum (s * pred + t - gt)^2 over valid pixels.

    Relative (affine-invariant) depth is only defined up to such a map, so it is evaluated after it.
    """
    ok = np.isfinite(pred) & np.isfinite(gt) & (gt > 0) if mask is None else _valid(pred, gt, mask)
    p, g = pred[ok].astype(np.float64), gt[ok].astype(np.float64)
    if p.size < 2:
        raise ValueError("align_scale_shift needs at least two valid pixels")
    X = np.stack([p, np.ones_like(p)], axis=1)
    (s, t), *_ = np.linalg.lstsq(X, g, rcond=None)
    return float(s), float(t)


def _aligned(pred, gt, mask, align):
    if align == "none":
        return pred.astype(np.float64)
    if align == "scale_shift":
        s, t = align_scale_shift(pred, gt, mask)
        return s * pred.astype(np.float64) + t
    if align == "median_scale":
        return median_scale(pred, gt, mask) * pred.astype(np.float64)
    raise ValueError(f"align must be 'none', 'scale_shift' or 'median_scale', got {align!r}")


def median_scale(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Global scale s = median(gt / pred) over valid pixels (the normal-integration convention)."""
    ok = _valid(pred, gt, mask) & (pred != 0)
    return float(np.median(gt[ok] / pred[ok]))


def abs_rel(pred, gt, mask=None, align="none") -> float:
    """Mean |pred - gt| / gt over valid pixels (after the chosen alignment)."""
    ok = _valid(pred, gt, mask)
    p = _aligned(pred, gt, mask, align)
    return float(np.mean(np.abs(p[ok] - gt[ok]) / gt[ok]))


def delta_accuracy(pred, gt, threshold=1.25, mask=None, align="none") -> float:
    """Fraction of valid pixels with max(pred/gt, gt/pred) < threshold (delta1: 1.25, delta2: 1.25^2)."""
    ok = _valid(pred, gt, mask)
    p = _aligned(pred, gt, mask, align)[ok]
    g = gt[ok].astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.maximum(p / g, g / p)
    ratio = np.where(p > 0, ratio, np.inf)  # a non-positive aligned depth is never accurate
    return float(np.mean(ratio < threshold))


def delta1(pred, gt, mask=None, align="none") -> float:
    return delta_accuracy(pred, gt, 1.25, mask, align)


def delta2(pred, gt, mask=None, align="none") -> float:
    return delta_accuracy(pred, gt, 1.25 ** 2, mask, align)


def made(pred, gt, mask=None, align="median_scale") -> float:
    """Mean absolute depth error (same units as gt); normal integration uses the median-scale fit."""
    ok = _valid(pred, gt, mask)
    p = _aligned(pred, gt, mask, align)
    return float(np.mean(np.abs(p[ok] - gt[ok])))


def normal_angular_errors(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None
                          ) -> np.ndarray:
    """Per-pixel angle in degrees between normals [...,3], over pixels where both are non-zero."""
    if pred.shape != gt.shape or pred.shape[-1] != 3:
        raise ValueError(f"normals must both be [...,3] of one shape, got {pred.shape}, {gt.shape}")
    pn, gn = np.linalg.norm(pred, axis=-1), np.linalg.norm(gt, axis=-1)
    ok = (pn > 0) & (gn > 0) & np.isfinite(pn) & np.isfinite(gn)
    if mask is not None:
        ok &= mask.astype(bool)
    cos = np.sum(pred[ok] * gt[ok], axis=-1) / (pn[ok] * gn[ok])
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def normal_metrics(pred, gt, mask=None) -> dict[str, float]:
    """Mean and median angular error (degrees) and the percentage of pixels under 11.25 degrees."""
    err = normal_angular_errors(pred, gt, mask)
    if err.size == 0:
        raise ValueError("normal_metrics: no pixel has both normals")
    return {"mean_deg": float(err.mean()), "median_deg": float(np.median(err)),
            "pct_11_25": float(100.0 * np.mean(err < 11.25))}


def psnr(pred, gt, data_range: float, max_db: float | None = None) -> float:
    """PSNR in dB of pred against gt over every element, 10 log10(data_range^2 / MSE), computed by
    torchmetrics. Arrays or tensors of one shape (pick pixels first: pred[mask], gt[mask]); integer
    inputs are compared as float32. Identical inputs give inf, or `max_db` when given (a ceiling
    that keeps a mean over clips finite)."""
    import torch
    from torchmetrics.functional.image import peak_signal_noise_ratio

    p, g = torch.as_tensor(pred), torch.as_tensor(gt)
    if p.shape != g.shape:
        raise ValueError(f"psnr: pred and gt shapes differ: {tuple(p.shape)} vs {tuple(g.shape)}")
    if p.numel() == 0:
        raise ValueError("psnr: no elements to compare")
    value = float(peak_signal_noise_ratio(p, g, data_range=data_range))
    return value if max_db is None else min(value, max_db)


def chamfer_l1(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Chamfer L1: mean nearest-neighbour Euclidean distance a->b plus b->a, halved.

    ("L1" as in the reconstruction literature: distances are not squared.) Uses KD-trees.
    """
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != 3 or b.shape[1] != 3:
        raise ValueError(f"point clouds must be [N,3], got {a.shape} and {b.shape}")
    if len(a) == 0 or len(b) == 0:
        raise ValueError("chamfer_l1 needs two non-empty point clouds")
    d_ab, _ = cKDTree(b).query(a, workers=-1)
    d_ba, _ = cKDTree(a).query(b, workers=-1)
    return float(0.5 * (d_ab.mean() + d_ba.mean()))
