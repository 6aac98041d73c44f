"""The point splatting renderer on hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest

from world_model.eval.render import splat

K = np.array([[10.0, 0, 2], [0, 10.0, 1], [0, 0, 1]])     # 5 x 3 image, principal point (2, 1)


def test_a_point_lands_on_the_hand_computed_pixel_and_the_nearest_wins():
    # (0.1, 0.1, 1) -> u = 10 * 0.1 + 2 = 3, v = 10 * 0.1 + 1 = 2; a farther red point on the same ray.
    pts = np.array([[0.1, 0.1, 1.0], [0.2, 0.2, 2.0], [0.0, 0.0, 1.0]])
    cols = np.array([[0, 255, 0], [255, 0, 0], [0, 0, 255]], np.uint8)
    r = splat(pts, cols, K, np.eye(4), 3, 5)
    assert r.mask.sum() == 2 and r.mask[2, 3] and r.mask[1, 2]
    assert r.rgb[2, 3].tolist() == [0, 255, 0] and r.depth[2, 3] == pytest.approx(1.0)
    assert r.rgb[1, 2].tolist() == [0, 0, 255] and r.rgb[0, 0].tolist() == [0, 0, 0]


def test_camera_pose_points_behind_and_outside_and_radius():
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, -1.0]              # the camera 1 m behind the origin looks along +z
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -2.0], [5.0, 0.0, 0.0]])   # seen, behind, off-image
    r = splat(pts, np.full((3, 3), 200, np.uint8), K, T, 3, 5)
    assert r.mask.sum() == 1 and r.depth[1, 2] == pytest.approx(1.0)
    r1 = splat(pts[:1], np.full((1, 3), 200, np.uint8), K, T, 3, 5, radius=1, background=7)
    assert r1.mask[0:3, 1:4].all() and r1.mask.sum() == 9 and r1.rgb[0, 0].tolist() == [7, 7, 7]


def test_shapes_are_checked():
    with pytest.raises(ValueError, match="points must be"):
        splat(np.zeros((3, 2)), np.zeros((3, 3)), K, np.eye(4), 3, 5)
    with pytest.raises(ValueError, match="colors must be"):
        splat(np.zeros((3, 3)), np.zeros((2, 3)), K, np.eye(4), 3, 5)
