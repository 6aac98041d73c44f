"""Temporal reconstruction pieces: flow, masks, depth kinds, PLY, and a small end-to-end clip."""

import numpy as np
import pytest

from world_model.common import metrics as M
from world_model.reconstruct.depth_kind import fit_to_reference, relative_to_metric, to_metric
from world_model.reconstruct.flow import invert_forward_flow, motion_masks, warp_depth
from world_model.reconstruct.pointcloud import read_ply, write_clip_ply, write_ply
from world_model.reconstruct.presets import PRESETS, get_preset
from world_model.reconstruct.synthetic import corrupt, procedural_clip
from world_model.reconstruct.temporal import reconstruct_clip


def test_invert_forward_flow_translation():
    fwd = np.zeros((20, 30, 2), np.float32)
    fwd[..., 0], fwd[..., 1] = 2.0, -1.0
    back = invert_forward_flow(fwd)
    assert np.allclose(back[5:-5, 5:-5], [-2.0, 1.0])


def test_warp_depth_follows_backward_flow():
    prev = np.tile(np.linspace(1.0, 2.0, 30), (20, 1))
    back = np.zeros((20, 30, 2), np.float32)
    back[..., 0] = -3.0  # each pixel was 3 columns to the left in the previous frame
    w = warp_depth(prev, back)
    assert np.allclose(w[:, 3:], prev[:, :-3], atol=1e-6) and np.all(w[:, :3] == 0)


def test_motion_masks_follow_the_paper():
    back = np.zeros((3, 4, 4, 2), np.float32)
    back[1, 0, 0] = (5, 0)  # moving in frame 1 only
    dyn, bg = motion_masks(back, threshold=1.0)
    assert dyn[1, 0, 0] and not bg[1, 0, 0]
    assert not dyn[2, 0, 0] and not bg[2, 0, 0]  # static now but moving before: not background
    assert bg[2, 1, 1] and bg[1, 1, 1]


def test_depth_kind_conversions():
    gt = np.linspace(0.5, 2.0, 12).reshape(3, 4)
    rel = (gt - 0.5) / 1.5
    assert np.allclose(relative_to_metric(rel, 0.5, 2.0), gt)
    assert np.allclose(fit_to_reference(rel, "relative", gt), gt)
    disp = 3.0 / gt + 1.0  # affine in inverse depth
    assert np.allclose(fit_to_reference(disp, "disparity", gt), gt)
    with pytest.raises(ValueError):
        to_metric(rel, "relative")


def test_ply_round_trip(tmp_path):
    pts = np.random.default_rng(0).normal(size=(10, 3)).astype(np.float32)
    cols = np.arange(30, dtype=np.uint8).reshape(10, 3)
    p, c = read_ply(write_ply(tmp_path / "a.ply", pts, cols))
    assert np.array_equal(p, pts) and np.array_equal(c, cols)
    paths = write_clip_ply(tmp_path / "clip", [pts, pts[:3]], [cols, cols[:3]])
    assert [x.name for x in paths] == ["frame_000000.ply", "frame_000001.ply"]


def test_presets_map_the_paper_table():
    assert get_preset("rlbench").lambda_rd == 2 and PRESETS["rt1"].lambda_cb == 200
    with pytest.raises(ValueError):
        get_preset("nope")


def test_reconstruct_clip_improves_corrupted_depth():
    clip = procedural_clip(frames=4, height=40, width=40, seed=1)
    d, n = corrupt(clip.depth, clip.normal, seed=2, flicker=0.0, shift=0.0, noise=0.03)
    res = reconstruct_clip(clip.rgb, d, clip.normal, clip.K, clip.T_world_cam, flow=clip.flow)
    assert res.depth.shape == clip.depth.shape and len(res.points) == 4
    ok = clip.depth > 0
    raw = np.mean([M.abs_rel(d[t], clip.depth[t], ok[t]) for t in range(4)])
    ours = np.mean([M.abs_rel(res.depth[t], clip.depth[t], ok[t]) for t in range(4)])
    assert ours < 0.7 * raw
    assert res.points[0].shape[1] == 3 and res.colors[0].dtype == np.uint8


def test_relative_depth_clip_with_near_far():
    clip = procedural_clip(frames=2, height=24, width=24, seed=0)
    ok = clip.depth > 0
    near, far = clip.depth[ok].min(), clip.depth[ok].max()
    rel = np.where(ok, (clip.depth - near) / (far - near), 0.0)
    res = reconstruct_clip(clip.rgb, rel, clip.normal, clip.K, clip.T_world_cam, flow=clip.flow,
                           depth_kind="relative", near=near, far=far, valid=ok, make_points=False)
    assert M.abs_rel(res.depth[1], clip.depth[1], ok[1]) < 0.01


def test_pybullet_clip_is_a_busy_window_with_exact_flow():
    pytest.importorskip("pybullet")
    from world_model.reconstruct.synthetic import pybullet_clip

    clip = pybullet_clip(frames=4, height=32, width=32, seed=0)
    assert clip.depth.shape == (4, 32, 32) and clip.flow.shape == (4, 32, 32, 2)
    assert np.all(clip.flow[-1] == 0) and (clip.depth > 0).all()
    assert clip.moving.sum((1, 2)).min() > 0          # the arm moves in every frame of the window
    speed = np.linalg.norm(clip.flow[:-1], axis=-1)
    assert not (speed[~clip.moving[:-1]] > 0.5).any()  # moving covers everything the flow moves
    # the exact flow carries frame t's moving points onto frame t+1's depth
    t = 1
    v, u = np.nonzero(clip.moving[t] & (speed[t] > 0.5))
    uu = np.clip(np.rint(u + clip.flow[t][v, u, 0]).astype(int), 0, 31)
    vv = np.clip(np.rint(v + clip.flow[t][v, u, 1]).astype(int), 0, 31)
    assert np.median(np.abs(clip.depth[t + 1][vv, uu] - clip.depth[t][v, u])) < 0.05


def _square_scene(shift=3):
    """A near square (1 m) moving `shift` px right over a static far wall (3 m), 24x32."""
    depth = np.full((24, 32), 3.0)
    depth[8:16, 8:16] = 1.0
    fwd = np.zeros((24, 32, 2), np.float32)
    fwd[8:16, 8:16, 0] = shift
    return depth, fwd


def test_splatting_keeps_the_occluder_where_the_fixed_point_loses_it():
    from world_model.reconstruct.flow import splat_backward_flow

    depth, fwd = _square_scene()
    back, known = splat_backward_flow(fwd, depth)
    # the square now covers columns 11..18: all of it came from 3 px to the left
    assert np.allclose(back[8:16, 11:19, 0], -3) and known[8:16, 11:19].all()
    # its leading edge (columns 16..18) was wall in the previous frame, whose flow is 0: the
    # fixed-point inversion settles there on the covered wall
    assert np.allclose(invert_forward_flow(fwd)[8:16, 16:19], 0)
    # uncovered wall (columns 8..10) has no counterpart; the static wall elsewhere stays put
    assert not known[8:16, 8:11].any()
    assert np.allclose(back[:8], 0) and known[:8].all()
    with pytest.raises(ValueError, match="does not match"):
        splat_backward_flow(fwd[:, :-1], depth)


def test_consistency_target_drops_contradicted_and_unknown_pixels():
    from world_model.reconstruct.temporal import _consistency_target

    prev = np.full((10, 10), 2.0)
    given = np.full((10, 10), 2.1)              # 5 % off: a depth error, kept
    given[0, :] = 1.0                           # 0.69 in log-depth off: a wrong match, dropped
    known = np.ones((10, 10), bool)
    known[:, 0] = False
    tgt = _consistency_target(prev, np.zeros((10, 10, 2), np.float32), known, given)
    assert np.allclose(tgt[1:, 1:], 2.0)
    assert np.all(tgt[0] == 0) and np.all(tgt[:, 0] == 0)


def test_stored_backward_flow_is_used_as_it_is():
    from world_model.reconstruct.flow import backward_flows

    depth, fwd = _square_scene()
    rgb = np.zeros((2, 24, 32, 3), np.uint8)
    given_back = np.zeros((2, 24, 32, 2), np.float32)
    given_back[1, ..., 1] = 0.25
    back, known = backward_flows(rgb, np.stack([fwd, 0 * fwd]), np.stack([depth, depth]), given_back)
    assert np.array_equal(back, given_back) and known[1].all() and not known[0].any()
