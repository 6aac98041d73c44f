"""Point sampling and the change feature, on hand-made clouds with hand-computed answers."""

from __future__ import annotations

import numpy as np
import pytest

from world_model.policy.states import (
    CHANGE_REACH,
    CLOUD_CENTRE,
    CLOUD_SCALE,
    State,
    change_feature,
    sample_cloud,
    sample_with_change,
)


def _state(points) -> State:
    pts = np.asarray(points, np.float32)
    return State({}, _cloud=np.concatenate([pts, np.full_like(pts, 0.5)], axis=1))


def test_change_feature_hand_computed():
    other = _state([[0.0, 0.0, 0.4]])
    # network units are (metres - CLOUD_CENTRE) / CLOUD_SCALE; the feature is the distance in them
    # over CHANGE_REACH, clipped at 1: a point half a reach away (in metres: 0.5 * 0.05 * 0.6 = 1.5 cm)
    # gives 0.5, one 30 cm away gives 1
    half = 0.5 * CHANGE_REACH * float(CLOUD_SCALE)
    pts = (np.array([[0.0, 0.0, 0.4], [half, 0.0, 0.4], [0.3, 0.0, 0.4]]) - CLOUD_CENTRE) / CLOUD_SCALE
    np.testing.assert_allclose(change_feature(pts, other), [0.0, 0.5, 1.0], atol=1e-6)
    assert np.all(change_feature(pts, _state(np.zeros((0, 3)))) == 1.0)     # nothing to compare with


def test_sample_with_change_draws_a_share_from_what_moved():
    table = np.c_[np.random.default_rng(0).uniform(-0.5, 0.5, (500, 2)), np.zeros(500)]
    still = np.c_[np.full(50, 0.2), np.zeros(50), np.linspace(0.1, 0.3, 50)]
    hand_then, hand_now = still[:10] + [0.0, 0.3, 0.0], still[:10] + [0.0, -0.3, 0.0]
    now = _state(np.concatenate([table, still, hand_now]))
    before = _state(np.concatenate([table, still, hand_then]))
    pts = sample_with_change(now, before, 64, np.random.default_rng(1), share=0.25)
    assert pts.shape == (64, 7)
    moved = pts[:, 6] >= 0.5
    assert moved[:16].all()                      # the first quarter comes from the moved hand
    assert moved.sum() >= 16 and np.allclose(now.change_against(before)[-10:], 1.0)
    assert np.allclose(now.change_against(before)[:550], 0.0)
    # the same cached change comes back for the same other state, a fresh one for another
    assert now.change_against(before) is now.change_against(before)
    assert not np.allclose(now.change_against(now), now.change_against(before))


def test_sampling_is_stratified_and_seeded():
    cloud = _state(np.c_[np.zeros((100, 2)), np.r_[np.zeros(90), np.full(10, 0.2)]]).cloud()
    a = sample_cloud(cloud, 20, np.random.default_rng(3))
    b = sample_cloud(cloud, 20, np.random.default_rng(3))
    assert np.array_equal(a, b)
    assert (a[:, 2] > (0.01 - 0.4) / CLOUD_SCALE).sum() == 10       # half above the table top
    assert sample_cloud(cloud[:0], 5, np.random.default_rng(0)).shape == (5, 6)


def test_unknown_head_is_refused():
    from world_model.policy.pointnet import PointCloudID

    with pytest.raises(ValueError, match="head 'mean' unknown"):
        PointCloudID(points=8, head="mean")


def test_gripper_state_comes_from_proprioception():
    from dataengine.errors import InputError
    from world_model.policy.states import gripper_closed_now

    open_, closed = State({}, robot=np.r_[np.zeros(9), 0.0]), State({}, robot=np.r_[np.zeros(9), 1.0])
    np.testing.assert_array_equal(gripper_closed_now([open_, closed, closed]), [[0.0], [1.0], [1.0]])
    with pytest.raises(InputError, match="state 1 of the batch has no robot state"):
        gripper_closed_now([open_, _state([[0.0, 0.0, 0.1]])])


def test_moved_share_hand_computed():
    from world_model.policy.pointnet import moved_share

    table = np.c_[np.linspace(-0.5, 0.5, 84), np.zeros(84), np.zeros(84)]
    hand = np.c_[np.zeros(16), np.full(16, 0.3), np.linspace(0.2, 0.3, 16)]
    now, before = _state(np.concatenate([table, hand])), _state(np.concatenate([table, hand - [0, 0.6, 0]]))
    assert moved_share(now, before) == pytest.approx(np.sqrt(16 / 100))   # 16 of 100 points moved in
    assert moved_share(now, now) == 0.0
