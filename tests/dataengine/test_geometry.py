import numpy as np
import pytest

from dataengine import geometry as g


def test_backproject_hand_computed():
    K = np.array([[100.0, 0, 2], [0, 50.0, 1], [0, 0, 1]])
    depth = np.zeros((3, 4))
    depth[2, 3] = 2.0  # pixel u=3, v=2
    P = g.backproject(depth, K)
    # x = (3-2)/100*2 = 0.02, y = (2-1)/50*2 = 0.04
    np.testing.assert_allclose(P[2, 3], [0.02, 0.04, 2.0])
    np.testing.assert_allclose(g.project(P[2, 3], K), [3, 2])


def test_depth_to_normals_fronto_parallel_and_tilted_plane():
    K = g.intrinsics_from_fov(32, 24, 60)
    n = g.depth_to_normals(np.full((24, 32), 1.5), K)
    np.testing.assert_allclose(n[5:-5, 5:-5], np.broadcast_to([0, 0, -1], n[5:-5, 5:-5].shape), atol=1e-6)
    # Plane z = 1 + 0.5 x (camera frame): normal ~ (0.5, 0, -1)/|.| facing the camera.
    u, v = g.pixel_grid(24, 32)
    xr = (u - K[0, 2]) / K[0, 0]
    depth = 1.0 / (1 - 0.5 * xr)
    n = g.depth_to_normals(depth, K)
    expect = np.array([0.5, 0, -1]) / np.linalg.norm([0.5, 0, -1])
    np.testing.assert_allclose(n[12, 16], expect, atol=1e-6)
    assert (np.sum(n * g.backproject(depth, K), -1) < 0).all()


def test_depth_to_normals_invalid_pixels_get_zero():
    K = g.intrinsics_from_fov(8, 8, 60)
    depth = np.ones((8, 8))
    depth[:, 4:] = 0
    n = g.depth_to_normals(depth, K)
    assert np.all(n[:, 4:] == 0)
    np.testing.assert_allclose(np.linalg.norm(n[:, :4], axis=-1), 1, atol=1e-6)


def test_shape_checks():
    with pytest.raises(ValueError, match="depth must be"):
        g.depth_to_normals(np.ones((2, 3, 4)), np.eye(3))
    with pytest.raises(ValueError, match="K must be"):
        g.backproject(np.ones((2, 3)), np.eye(4))


def test_look_at_and_opengl_conversion():
    T = g.look_at((1, 0, 0), (0, 0, 0))
    np.testing.assert_allclose(T[:3, 2], [-1, 0, 0])       # z forward points at the target
    np.testing.assert_allclose(T[:3, 1], [0, 0, -1])       # y down is world -z
    X_cam = g.transform_points(np.linalg.inv(T), np.array([0.0, 0.0, 0.0]))
    np.testing.assert_allclose(X_cam, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(g.normals_to_opengl(np.array([0.1, 0.2, -0.9])), [0.1, -0.2, 0.9])


def test_intrinsics_follow_resize_and_crop():
    K = np.array([[10.0, 0, 3.5], [0, 10.0, 1.5], [0, 0, 1]])  # centre of an 8x4 image
    K2 = g.scale_intrinsics(K, 2, 2)
    assert K2[0, 2] == 7.5 and K2[1, 2] == 3.5 and K2[0, 0] == 20   # centre of 16x8
    K3 = g.crop_intrinsics(K2, 4, 2)
    assert K3[0, 2] == 3.5 and K3[1, 2] == 1.5
