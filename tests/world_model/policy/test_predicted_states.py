"""Predicted keyframes to states: relative depth mapped to metres on the observed depth (an affine
fit on the predicted first frame, checked by hand), the observation's K and pose, clouds cut as an
observed state's."""

from __future__ import annotations

import numpy as np
import pytest

from dataengine.errors import InputError
from world_model.policy.predicted_states import PredictedView, fit_metric, predicted_states, to_metric
from world_model.policy.states import State, View


def test_fit_metric_and_to_metric_by_hand():
    rel = np.array([[0.0, 0.5], [1.0, 0.25]], np.float32)
    measured = np.array([[0.5, 1.25], [0.0, 0.875]], np.float32)     # 0.5 + 1.5 rel; one invalid pixel
    a, b = fit_metric(rel, measured)
    assert a == pytest.approx(1.5, abs=1e-9) and b == pytest.approx(0.5, abs=1e-9)
    later = np.array([[0.2, 1.0], [0.6, 0.0]], np.float32)
    assert np.allclose(to_metric(later, a, b), [[0.8, 2.0], [1.4, 0.5]], atol=1e-6)
    assert to_metric(np.array([0.2, 0.7], np.float32), -2.0, 1.0).tolist() == pytest.approx([0.6, 0.0])  # <= 0: invalid


def test_fit_metric_refuses_what_fixes_no_scale():
    with pytest.raises(InputError, match="flat"):
        fit_metric(np.full((2, 2), 0.3, np.float32), np.ones((2, 2), np.float32))
    with pytest.raises(InputError, match="1 valid depth pixels"):
        fit_metric(np.array([[0.0, 1.0]], np.float32), np.array([[0.0, 2.0]], np.float32))


def _observed(H: int = 8, W: int = 8) -> State:
    """A camera 1 m above the table looking down (OpenCV axes: z forward = world -z), depth a ramp."""
    K = np.array([[8.0, 0, W / 2], [0, 8.0, H / 2 - 1], [0, 0, 1]])
    T = np.array([[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, 1.0], [0, 0, 0, 1]])
    depth = np.tile(np.linspace(0.6, 1.0, W, dtype=np.float32), (H, 1))
    rgb = np.random.default_rng(0).integers(0, 255, (H, W, 3), dtype=np.uint8)
    return State({"front": View(rgb, depth, K, T)}, robot=np.zeros(10, np.float32), hand=np.eye(4, dtype=np.float32))


def test_a_prediction_of_the_present_gives_the_observed_state_back():
    now = _observed()
    d = now.views["front"].depth
    rel = (d - d.min()) / (d.max() - d.min())           # what the model's relative depth is: min-max, 0 = near
    pred = PredictedView(np.stack([now.views["front"].rgb] * 3), np.stack([rel] * 3))
    plan = predicted_states({"front": pred}, now)
    assert len(plan) == 2                                # frames 1..F-1: F - 1 future keyframes
    for s in plan:
        v = s.views["front"]
        assert np.allclose(v.depth, d, atol=1e-6) and v.K is now.views["front"].K
        assert v.T_world_cam is now.views["front"].T_world_cam
        assert s.robot is None and s.hand is None        # nothing measured about a predicted moment
        assert np.allclose(s.cloud(), now.cloud(), atol=1e-5) and len(s.cloud()) > 0   # cut alike


def test_predictions_at_the_model_size_are_resized_to_the_observation():
    now = _observed(8, 8)
    d = now.views["front"].depth
    small = (np.tile(np.linspace(0.0, 1.0, 4, dtype=np.float32), (4, 1)))
    pred = PredictedView(np.zeros((2, 4, 4, 3), np.uint8), np.stack([small, 1 - small]))
    (state,) = predicted_states({"front": pred}, now)
    assert state.views["front"].rgb.shape == (8, 8, 3) and state.views["front"].depth.shape == (8, 8)
    # nearest resize of the ramp, mapped with the fit against the observed ramp, then mirrored
    assert state.views["front"].depth[0, 0] > state.views["front"].depth[0, -1] > 0
    assert d[0, 0] < d[0, -1]


def test_rgb_only_predictions_have_no_cloud_and_missing_cameras_are_refused():
    now = _observed()
    pred = PredictedView(np.stack([now.views["front"].rgb] * 2), None)
    (state,) = predicted_states({"front": pred}, now)
    assert not state.views["front"].depth.any() and len(state.cloud()) == 0
    with pytest.raises(InputError, match="front"):
        predicted_states({"wrist": pred}, now)
    with pytest.raises(InputError, match="at least 2"):
        predicted_states({"front": PredictedView(pred.rgb[:1], None)}, now)


def test_keep_static_takes_the_observation_where_nothing_is_predicted_to_change():
    now = _observed(8, 8)
    d = now.views["front"].depth
    rel0 = np.tile(np.linspace(0.0, 1.0, 4, dtype=np.float32), (4, 1))       # at the model's 4x4
    rel1 = rel0.copy()
    rel1[1, 2] = 0.0                                                          # one model pixel moves nearer
    rgb = np.full((2, 4, 4, 3), 100, np.uint8)
    rgb[1, 3, 0] = 200                                                        # one pixel changes colour only
    pred = PredictedView(rgb, np.stack([rel0, rel1]))
    (whole,) = predicted_states({"front": pred}, now)
    (kept,) = predicted_states({"front": pred}, now, keep_static=True)
    changed = np.zeros((8, 8), bool)
    changed[2:4, 4:6] = changed[6:8, 0:2] = True                              # each model pixel is 2x2 here
    v = kept.views["front"]
    assert np.array_equal(v.depth[~changed], d[~changed])                     # the observation, exactly
    assert np.array_equal(v.rgb[~changed], now.views["front"].rgb[~changed])
    assert np.array_equal(v.depth[changed], whole.views["front"].depth[changed])   # the prediction there
    assert np.array_equal(v.rgb[changed], whole.views["front"].rgb[changed])
    assert not np.array_equal(whole.views["front"].depth, d)                 # without it: the resized prediction
