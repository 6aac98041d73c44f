"""Exact rigid-link flow: a hand-computed case, and a real PyBullet episode whose RGB the flow warps."""

import cv2
import numpy as np
import pytest

from dataengine.sources.pybullet.flow import clip_flows, link_code, rigid_flow

K = np.array([[100.0, 0, 32], [0, 100.0, 24], [0, 0, 1]])
H, W = 48, 64


def _plane(z=2.0):
    return np.full((H, W), z)


def test_translated_link_moves_by_f_dx_over_z():
    # Camera at the world origin looking down +z; the left half shows link (5, 0), the right half a
    # static body. The link moves 0.1 m along camera x: its pixels move f * 0.1 / z = 5 px in u.
    seg = np.full((H, W), link_code(9, -1), np.int32)
    seg[:, : W // 2] = link_code(5, 0)
    pose0 = {(5, 0): (np.eye(3), np.zeros(3))}
    pose1 = {(5, 0): (np.eye(3), np.array([0.1, 0.0, 0.0]))}
    flow, visible = rigid_flow(_plane(), seg, K, np.eye(4), np.eye(4), pose0, pose1, _plane())
    assert np.allclose(flow[:, : W // 2], (5.0, 0.0))
    assert np.allclose(flow[:, W // 2:], 0.0)
    # frame s's depth is the same plane everywhere, so every pixel that lands inside is visible
    assert visible.all()


def test_rotation_about_the_link_origin_and_camera_motion():
    # A link rotating 90 degrees about the camera's z axis through its own origin at (0, 0, 2):
    # the pixel at the principal point stays, one 10 px right of it goes 10 px down.
    seg = np.full((H, W), link_code(3, 1), np.int32)
    Rz = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    p = np.array([0.0, 0.0, 2.0])
    flow, _ = rigid_flow(_plane(), seg, K, np.eye(4), np.eye(4), {(3, 1): (np.eye(3), p)},
                         {(3, 1): (Rz, p)})
    assert np.allclose(flow[24, 32], 0.0, atol=1e-9)
    assert np.allclose(flow[24, 42], (-10.0, 10.0), atol=1e-9)
    # A static scene seen by a camera that moves 0.2 m along its x axis: pixels move -f 0.2 / z.
    T1 = np.eye(4)
    T1[0, 3] = 0.2
    flow, visible = rigid_flow(_plane(), seg, K, np.eye(4), T1, {}, {}, _plane())
    assert np.allclose(flow, (-10.0, 0.0))
    assert visible[:, 10:].all() and not visible[:, :10].any()


def test_occluded_points_are_not_visible_and_invalid_depth_has_no_flow():
    seg = np.full((H, W), link_code(1, -1), np.int32)
    depth = _plane()
    depth[0, 0] = 0.0
    nearer = _plane(1.0)                      # something in front of every point at frame s
    flow, visible = rigid_flow(depth, seg, K, np.eye(4), np.eye(4), {}, {}, nearer)
    assert not visible.any()
    assert np.all(flow[0, 0] == 0)
    fwd, bwd, vis = clip_flows(np.stack([depth, depth]), np.stack([seg, seg]), K,
                               np.stack([np.eye(4)] * 2), [{}, {}])
    assert np.all(fwd[-1] == 0) and np.all(bwd[0] == 0) and not vis[-1].any()
    assert vis[0].sum() == H * W - 1


def test_shape_mismatch_is_an_error():
    with pytest.raises(ValueError, match="segmentation"):
        rigid_flow(_plane(), np.zeros((H, W + 1), np.int32), K, np.eye(4), np.eye(4), {}, {})


@pytest.fixture(scope="module")
def episode():
    pytest.importorskip("pybullet")
    from dataengine.sources.pybullet import PyBulletSource

    params = PyBulletSource.Params(tasks=["pick_and_place"], cameras=["front", "wrist"], height=48,
                                   width=64, max_frames=8, flow=True)
    return PyBulletSource(params, "flow").episode(0, 0)


def test_exact_flow_warps_the_next_frame_onto_this_one(episode):
    # Independent check: the renderer's colours. Pulling frame t+1's RGB back along the flow must
    # match frame t on the moving, visible pixels far better than not moving them at all.
    for cam in episode.cameras:
        assert cam.flow.shape == cam.depth.shape + (2,) and cam.flow.dtype == np.float32
        assert cam.flow_backward.shape == cam.flow.shape and cam.flow_valid.dtype == bool
        assert cam.provenance["flow"]["name"] == "pybullet_rigid_links"
        v, u = np.mgrid[0:48, 0:64].astype(np.float32)
        err_flow, err_zero = [], []
        for t in range(len(cam.flow) - 1):
            f = cam.flow[t]
            warped = cv2.remap(cam.rgb[t + 1], u + f[..., 0], v + f[..., 1], cv2.INTER_LINEAR)
            moving = cam.flow_valid[t] & (np.linalg.norm(f, axis=-1) > 1.0)
            err_flow.append(np.abs(warped.astype(float) - cam.rgb[t])[moving].sum())
            err_zero.append(np.abs(cam.rgb[t + 1].astype(float) - cam.rgb[t])[moving].sum())
        assert sum(err_zero) > 0, cam.name
        assert sum(err_flow) < 0.4 * sum(err_zero), (cam.name, sum(err_flow), sum(err_zero))


def test_backward_flow_inverts_forward_flow_on_visible_pixels(episode):
    cam = episode.cameras[0]
    v, u = np.mgrid[0:48, 0:64].astype(np.float32)
    for t in range(len(cam.flow) - 1):
        f = cam.flow[t]
        back = cv2.remap(cam.flow_backward[t + 1], u + f[..., 0], v + f[..., 1], cv2.INTER_NEAREST)
        vis = cam.flow_valid[t]
        assert np.median(np.linalg.norm(f + back, axis=-1)[vis]) < 0.5
