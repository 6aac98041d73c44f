"""Scoring predictions of dataset clips (pipeline.TesserActPipeline.predict_clip) against the clip on
the pixels that move (where copying the first frame, the strongest simple baseline, is wrong).

Both a model and the copy-first-frame baseline go through the same conversions: predicted depth is
relative (0 = near) and is aligned to the clip's metric depth by one least-squares scale and shift
per clip before AbsRel; normals are compared as angles. Moving pixels: frames 1.. where the true
RGB differs from the first frame by more than MOVING_RGB grey levels (mean over channels) or the
true depth by more than MOVING_DEPTH_M.
"""

from __future__ import annotations

import numpy as np
import torch

from world_model.common import metrics as R

from . import batches
from . import modality_images as M

MOVING_RGB = 10.0
MOVING_DEPTH_M = 0.01


def copy_first_frame(item: dict) -> dict[str, np.ndarray]:
    """The baseline: the clip's first frame (RGB, depth, normals) for every frame, in the model's
    conventions (so it meets the same conversions as a prediction)."""
    b = batches.collate([item])
    imgs = batches.images(b)[:, :1].expand(-1, item["rgb"].shape[0], -1, -1, -1)
    return video_arrays(imgs)


def video_arrays(video: torch.Tensor) -> dict[str, np.ndarray]:
    """[B, T, 9, H, W] model images -> the first video's RGB, relative depth (float64) and normals."""
    v = video[:1]
    return {"rgb": M.image_to_rgb(v[:, :, :3])[0].permute(0, 2, 3, 1).numpy(),
            "depth": M.image_to_relative_depth(v[:, :, 3:6])[0, :, 0].numpy().astype(np.float64),
            "normal": M.image_to_normals(v[:, :, 6:9])[0].permute(0, 2, 3, 1).numpy()}


def moving_mask(item: dict) -> np.ndarray:
    """[T, H, W] bool: pixels of frames 1.. that change from the first frame."""
    rgb = item["rgb"].permute(0, 2, 3, 1).numpy().astype(np.float32)
    moving = np.abs(rgb - rgb[:1]).mean(axis=-1) > MOVING_RGB
    if "depth" in item:
        d = item["depth"][:, 0].numpy()
        moving |= (np.abs(d - d[:1]) > MOVING_DEPTH_M) & (d > 0) & (d[:1] > 0)
    moving[0] = False
    return moving


def score(pred: dict[str, np.ndarray], item: dict, mask: np.ndarray) -> dict[str, float]:
    """PSNR (RGB), AbsRel after per-clip scale-shift alignment (depth), mean angle (normals) on
    `mask`; NaN where the clip lacks the modality or the mask is empty."""
    out = {"moving_px": int(mask.sum())}
    gt_rgb = item["rgb"].permute(0, 2, 3, 1).numpy().astype(np.float64)
    # in grey levels; identical pixels capped at 120 dB so that means over clips stay finite
    out["psnr"] = R.psnr(pred["rgb"].astype(np.float64)[mask], gt_rgb[mask], 255.0, max_db=120.0) \
        if mask.any() else float("nan")
    out["abs_rel"] = _abs_rel(pred["depth"], item, mask)
    out["normal_deg"] = _normal_deg(pred["normal"], item, mask)
    return out


def _abs_rel(pred_depth: np.ndarray, item: dict, mask: np.ndarray) -> float:
    if "depth" not in item or item.get("depth_kind", "metric") != "metric":
        return float("nan")
    gt = item["depth"][:, 0].numpy().astype(np.float64)
    ok = mask & (gt > 0)
    if ok.sum() < 2:
        return float("nan")
    s, t = R.align_scale_shift(pred_depth, gt, ok)
    return float(np.mean(np.abs(s * pred_depth[ok] + t - gt[ok]) / gt[ok]))


def _normal_deg(pred_normal: np.ndarray, item: dict, mask: np.ndarray) -> float:
    if "normal" not in item:
        return float("nan")
    gt = item["normal"].permute(0, 2, 3, 1).numpy()
    err = R.normal_angular_errors(pred_normal, gt, mask)
    return float(err.mean()) if err.size else float("nan")
