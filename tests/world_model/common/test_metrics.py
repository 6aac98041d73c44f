"""Hand-computed cases for world_model.common.metrics."""

import numpy as np
import pytest

from world_model.common import metrics as M


def test_abs_rel_hand_computed():
    gt = np.array([[1.0, 2.0], [4.0, 0.0]])  # the 0 is invalid and ignored
    pred = np.array([[1.5, 2.0], [3.0, 9.0]])
    # |1.5-1|/1 = 0.5, 0, |3-4|/4 = 0.25 -> mean 0.25
    assert M.abs_rel(pred, gt) == pytest.approx(0.25)


def test_delta_thresholds_hand_computed():
    gt = np.array([1.0, 1.0, 1.0, 1.0])
    pred = np.array([1.2, 0.7, 1.5, 2.0])  # ratios 1.2, 1.4286, 1.5, 2.0
    assert M.delta1(pred, gt) == pytest.approx(0.25)
    assert M.delta2(pred, gt) == pytest.approx(0.75)  # 1.5625 threshold


def test_scale_shift_alignment_recovers_affine_depth():
    gt = np.linspace(1.0, 3.0, 20).reshape(4, 5)
    rel = (gt - 0.5) / 4.0
    s, t = M.align_scale_shift(rel, gt)
    assert (s, t) == pytest.approx((4.0, 0.5))
    assert M.abs_rel(rel, gt, align="scale_shift") == pytest.approx(0.0, abs=1e-12)
    assert M.delta1(rel, gt, align="scale_shift") == 1.0


def test_mask_restricts_pixels():
    gt = np.array([1.0, 1.0])
    pred = np.array([2.0, 1.0])
    assert M.abs_rel(pred, gt, mask=np.array([False, True])) == 0.0


def test_made_uses_median_scale():
    gt = np.array([10.0, 20.0, 30.0])
    pred = np.array([1.0, 2.0, 3.3])  # ratios 10, 10, 9.09 -> median 10 -> errors 0, 0, 3
    assert M.made(pred, gt) == pytest.approx(1.0)
    assert M.made(pred * 10, gt, align="none") == pytest.approx(1.0)


def test_normal_metrics_hand_computed():
    gt = np.tile([0.0, 0.0, 1.0], (4, 1))
    a = np.radians([0.0, 10.0, 20.0, 90.0])
    pred = np.stack([np.sin(a), np.zeros(4), np.cos(a)], axis=1) * 3.0  # unnormalised on purpose
    r = M.normal_metrics(pred, gt)
    assert r["mean_deg"] == pytest.approx(30.0)
    assert r["median_deg"] == pytest.approx(15.0)
    assert r["pct_11_25"] == pytest.approx(50.0)


def test_normal_metrics_skip_zero_normals():
    gt = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    pred = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    assert M.normal_angular_errors(pred, gt).tolist() == [0.0]


def test_chamfer_l1_hand_computed():
    a = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    b = np.array([[0.0, 0, 0], [3.0, 0, 0]])
    # a->b: 0, 1 (mean 0.5); b->a: 0, 2 (mean 1.0); half the sum: 0.75
    assert M.chamfer_l1(a, b) == pytest.approx(0.75)
    assert M.chamfer_l1(a, a) == 0.0


def test_psnr_by_hand_and_as_torchmetrics():
    import torch
    from torchmetrics.functional.image import peak_signal_noise_ratio

    gt = np.zeros(4)                                  # (torchmetrics' dB are float32: rel 1e-6)
    assert M.psnr(np.full(4, 10.0), gt, 255.0) == pytest.approx(10 * np.log10(255 ** 2 / 100), rel=1e-6)
    assert M.psnr(np.array([0.5, 0.0]), np.zeros(2), 1.0) == pytest.approx(10 * np.log10(8), rel=1e-6)
    assert M.psnr(gt, gt, 255.0) == np.inf and M.psnr(gt, gt, 255.0, max_db=120.0) == 120.0
    rng = np.random.default_rng(0)
    p, g = torch.from_numpy(rng.random((2, 3, 5, 5))).float(), torch.from_numpy(rng.random((2, 3, 5, 5))).float()
    assert M.psnr(p, g, 1.0) == float(peak_signal_noise_ratio(p, g, data_range=1.0))
    a = rng.integers(0, 255, (3, 4), dtype=np.uint8)                  # integers compared as float: no wrap
    assert M.psnr(a, 255 - a, 255.0) == pytest.approx(
        10 * np.log10(255 ** 2 / np.mean((a.astype(float) - (255 - a)) ** 2)), rel=1e-6)
    with pytest.raises(ValueError, match="shapes differ"):
        M.psnr(np.ones(3), np.ones(4), 1.0)
    with pytest.raises(ValueError, match="no elements"):
        M.psnr(np.ones(0), np.ones(0), 1.0)


def test_shape_checks():
    with pytest.raises(ValueError):
        M.abs_rel(np.ones(3), np.ones(4))
    with pytest.raises(ValueError):
        M.chamfer_l1(np.ones((3, 2)), np.ones((3, 3)))
    with pytest.raises(ValueError):
        M.normal_metrics(np.ones((2, 3)), np.ones((3, 3)))
