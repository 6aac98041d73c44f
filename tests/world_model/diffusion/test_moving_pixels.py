"""Scoring predictions on moving pixels: hand-computed cases and the copy-first-frame baseline."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from world_model.diffusion.moving_pixels import copy_first_frame, moving_mask, score


def _item(T=3, H=4, W=4):
    rgb = torch.zeros(T, 3, H, W, dtype=torch.uint8)
    rgb[1:, :, 0, 0] = 200                                   # one pixel changes after frame 0
    depth = torch.full((T, 1, H, W), 2.0)
    depth[1:, :, 1, 1] = 1.0                                  # another moves in depth
    normal = torch.zeros(T, 3, H, W)
    normal[:, 2] = -1.0                                       # facing the camera
    return {"rgb": rgb, "depth": depth, "normal": normal, "depth_kind": "metric", "instruction": "x",
            "embodiment": "franka_panda", "key": "k"}


def test_moving_mask_finds_colour_and_depth_changes_after_frame_0():
    m = moving_mask(_item())
    assert not m[0].any() and m[1:, 0, 0].all() and m[1:, 1, 1].all() and m.sum() == 4


def test_copy_first_frame_scores_as_computed_by_hand():
    item = _item()
    pred = copy_first_frame(item)
    assert pred["rgb"].shape == (3, 4, 4, 3) and (pred["rgb"] == 0).all()
    s = score(pred, item, moving_mask(item))
    # RGB: 2 of 4 moving pixels are off by 200 in every channel, 2 are exact
    assert s["psnr"] == pytest.approx(10 * np.log10(255 ** 2 / (200 ** 2 * 6 / 12)), rel=1e-6)   # float32 dB
    assert s["normal_deg"] == pytest.approx(0.0, abs=1e-3)
    assert s["moving_px"] == 4 and np.isfinite(s["abs_rel"])


def test_a_perfect_prediction_scores_perfectly():
    item = _item()
    rel = 1 - (2.0 - item["depth"][:, 0].numpy()) / 1.0          # any affine map of the truth
    pred = {"rgb": item["rgb"].permute(0, 2, 3, 1).numpy(), "depth": rel,
            "normal": item["normal"].permute(0, 2, 3, 1).numpy()}
    s = score(pred, item, moving_mask(item))
    assert s["psnr"] == pytest.approx(120.0) and s["abs_rel"] == pytest.approx(0.0, abs=1e-9)
