"""near/far for relative depth fitted from the normals, and the "arm-jump" case of issue 18: given
relative depth and normals that disagree on a moving object (as generated videos do) must not send
the object off in depth when the user gives no --near/--far."""

import numpy as np
import pytest

from world_model.reconstruct.near_far import DEFAULT_NEAR, choose_range, fit_ratio
from world_model.reconstruct.synthetic import corrupt, procedural_clip
from world_model.reconstruct.temporal import reconstruct_clip


@pytest.fixture(scope="module")
def clip():
    """A procedural clip (table, spheres, one moving) as relative depth in [0, 1] with noisy normals
    whose moving sphere is tilted by 25 deg from frame 3 on: its normals contradict its depth."""
    c = procedural_clip(frames=6, height=48, width=64)
    ok = c.valid
    lo, hi = c.depth[ok].min(), c.depth[ok].max()
    rel = np.where(ok, (c.depth - lo) / (hi - lo), 0.0)
    _, noisy = corrupt(c.depth, c.normal, seed=0)
    normal = np.where(ok[..., None], noisy, c.normal)
    a = np.radians(25)
    tilt = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    bad = c.moving.copy()
    bad[:3] = False
    normal = np.where(bad[..., None], normal @ tilt.T, normal)
    return c, rel, normal, hi / lo


def test_the_ratio_is_fitted_and_the_scale_comes_from_the_plane_given(clip):
    c, rel, normal, true_ratio = clip
    ratio, deg = fit_ratio(rel, normal, c.K, "relative", c.valid)
    assert ratio == pytest.approx(true_ratio, rel=0.05) and deg < 5
    r = choose_range(rel, normal, c.K, "relative", valid=c.valid)
    assert r.fitted and r.near == DEFAULT_NEAR and r.far == pytest.approx(ratio)
    r = choose_range(rel, normal, c.K, "relative", far=3.0, valid=c.valid)
    assert r.far == 3.0 and r.near == pytest.approx(3.0 / ratio)
    r = choose_range(rel, normal, c.K, "relative", near=0.5, far=2.0)
    assert (r.near, r.far, r.fitted) == (0.5, 2.0, False)
    with pytest.raises(ValueError, match="near < far"):
        choose_range(rel, normal, c.K, "relative", near=2.0, far=1.0)
    disparity = np.where(c.valid, 1.0 / c.depth, 0.0)       # inverse depth: the same ratio
    assert fit_ratio(disparity, normal, c.K, "disparity", c.valid)[0] == pytest.approx(true_ratio, rel=0.05)


def _moving_errors(c, res):
    """Per frame: median relative depth error of the moving sphere and of the static scene, after the
    one global scale that relative depth leaves open (fitted on frame 0's static pixels)."""
    static0 = c.valid[0] & ~c.moving[0]
    s = np.median(c.depth[0][static0] / res.depth[0][static0])
    err = lambda t, m: np.median(np.abs(s * res.depth[t][m] / c.depth[t][m] - 1))  # noqa: E731
    moving = [err(t, c.moving[t] & c.valid[t]) for t in range(len(res.depth))]
    static = [err(t, ~c.moving[t] & c.valid[t]) for t in range(len(res.depth))]
    return np.array(moving), np.array(static)


def test_disagreeing_normals_do_not_send_the_moving_object_off_in_depth(clip):
    c, rel, normal, _ = clip
    r = choose_range(rel, normal, c.K, "relative", valid=c.valid)
    solve = lambda near, far, n=6: reconstruct_clip(  # noqa: E731
        c.rgb[:n], rel[:n], normal[:n], c.K, c.T_world_cam[:n], flow=c.flow[:n], depth_kind="relative",
        near=near, far=far, valid=c.valid[:n], make_points=False)
    moving, static = _moving_errors(c, solve(r.near, r.far))
    assert moving.max() < 0.2 and static.max() < 0.01          # within 20 % of the truth every frame
    # A guessed range 4x too wide (the 0.5/2 m against a clip that wants ~1.5) is what made the
    # arm jump: the same clip then goes wrong by far more, so this test would see the jump come back.
    moving_bad, static_bad = _moving_errors(c, solve(r.near, r.near * 4 * (r.far / r.near), n=2))
    assert moving_bad.min() > 2 * moving.max() and static_bad.max() > 0.1


def test_the_command_fits_the_range_when_none_is_given_and_says_so(tmp_path, capsys):
    import json

    from dataengine.episode import CameraClip, Episode
    from dataengine.episode_writer import write_episodes
    from world_model.cli import main

    c = procedural_clip(frames=3, height=24, width=32)
    lo, hi = c.depth[c.valid].min(), c.depth[c.valid].max()
    rel = np.where(c.valid, (c.depth - lo) / (hi - lo), 0.0).astype(np.float32)
    cam = CameraClip("front", c.rgb, c.K, c.T_world_cam, depth=rel, depth_kind="relative",
                     normal=c.normal.astype(np.float32))
    data = write_episodes([Episode("e-000000", "e", 0, 10.0, "", "", [cam])], tmp_path / "ds", "t")
    assert main(["reconstruct", str(data), "--out", str(tmp_path / "out"), "--far", "3", "--no-ply"]) == 0
    assert "(fitted)" in capsys.readouterr().out
    (clip,) = json.loads((tmp_path / "out" / "summary.json").read_text())["clips"].values()
    rng = clip["depth_range"]
    assert rng["fitted"] and rng["far"] == 3.0 and rng["far"] / rng["near"] == pytest.approx(hi / lo, rel=0.1)
