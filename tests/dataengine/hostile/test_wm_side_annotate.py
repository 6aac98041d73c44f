"""Bring-your-own depth with NaN, inf or negative values (issue 32, cause 8): `dataengine annotate`
stops with exit 2 naming the file, the frame, the count and the first pixel, as
docs/real_videos.md promises, and writes no dataset; 0 stays "no measurement". The unit of a
float .npy is annotate's `--depth-scale` (default 0.001: millimetres), stated, not guessed."""

from __future__ import annotations

import numpy as np
import pytest

from dataengine import open_dataset
from tests.dataengine.sources.real_media import sliding_frames, write_frame_folder

from . import craft

T, H, W = 3, 16, 24
ARGS = ("--workers", "0", "--quiet", "--flow", "none")


def _frames_with_depth(tmp_path, depth: np.ndarray):
    """A frame folder ep0/ with float32 depth/frame_t.npy for each colour frame."""
    ep = write_frame_folder(tmp_path / "in" / "ep0", sliding_frames(T, height=H, width=W))
    (ep / "depth").mkdir()
    for t in range(T):
        np.save(ep / "depth" / f"frame_{t}.npy", depth[t].astype(np.float32))
    return tmp_path / "in"


def _plane_mm():
    return np.full((T, H, W), 900.0, np.float32)


def _with(value, t=1, r=2, c=5):
    d = _plane_mm()
    d[t, r, c] = value
    return d


@pytest.mark.parametrize("depth,kind,expected", [
    (_with(np.nan), "metric", "ep0/depth/frame_1.npy (frame 1, frame_1.png): 1 of 384 depth values are "
                              "NaN, inf or negative (first at row 2, column 5: nan)"),
    (_with(np.inf), "metric", "frame_1.npy (frame 1, frame_1.png): 1 of 384"),
    (_with(-np.inf), "metric", "(first at row 2, column 5: -inf)"),
    (_with(-3.0), "metric", "(first at row 2, column 5: -3.0)"),
    (np.full((T, H, W), np.inf, np.float32), "metric", "frame_0.npy (frame 0, frame_0.png): 384 of 384"),
    (_with(np.nan) / 1000.0, "relative", "1 of 384 depth values are NaN or inf"),
    (_with(np.inf), "disparity", "1 of 384 depth values are NaN or inf"),
], ids=["nan", "plus-inf", "minus-inf", "negative", "all-inf", "relative-nan", "disparity-inf"])
def test_non_finite_or_negative_given_depth_is_an_error_naming_file_and_frame(tmp_path, depth, kind, expected):
    inputs = _frames_with_depth(tmp_path, depth)
    out = tmp_path / "ds"
    proc = craft.run_cli("annotate", str(inputs), "--depth-folder", "depth", "--depth-kind", kind,
                         "--out", str(out), *ARGS)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert expected in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert not (out / "manifest.json").exists()


def test_zero_is_no_measurement_and_builds(tmp_path):
    inputs = _frames_with_depth(tmp_path, _with(0.0))
    proc = craft.run_cli("annotate", str(inputs), "--depth-folder", "depth", "--out", str(tmp_path / "ds"), *ARGS)
    assert proc.returncode == 0, proc.stderr
    depth = next(iter(open_dataset(tmp_path / "ds")))["depth"][:, 0].numpy()
    assert depth[1, 2, 5] == 0 and np.allclose(np.delete(depth.ravel(), 1 * H * W + 2 * W + 5), 0.9)


@pytest.mark.parametrize("scale,metres", [(None, 0.0009), ("1", 0.9)], ids=["default-mm", "scale-1-metres"])
def test_float_npy_depth_is_in_depth_scale_units(tmp_path, scale, metres):
    """0.9 stored: 0.9 mm by default (annotate's convention for every file type), 0.9 m with
    --depth-scale 1 (as a float .npy in metres needs)."""
    inputs = _frames_with_depth(tmp_path, _plane_mm() / 1000.0)
    extra = ("--depth-scale", scale) if scale else ()
    proc = craft.run_cli("annotate", str(inputs), "--depth-folder", "depth", "--out", str(tmp_path / "ds"),
                         *extra, *ARGS)
    assert proc.returncode == 0, proc.stderr
    depth = next(iter(open_dataset(tmp_path / "ds")))["depth"].numpy()
    assert np.allclose(depth, metres, atol=1e-4)


def test_under_skip_the_bad_episode_is_skipped_counted_and_named(tmp_path):
    inputs = _frames_with_depth(tmp_path, _with(np.nan))
    good = write_frame_folder(inputs / "ep1", sliding_frames(T, height=H, width=W))
    (good / "depth").mkdir()
    for t in range(T):
        np.save(good / "depth" / f"frame_{t}.npy", _plane_mm()[t])
    proc = craft.run_cli("annotate", str(inputs), "--depth-folder", "depth", "--on-error", "skip",
                         "--out", str(tmp_path / "ds"), *ARGS)
    assert proc.returncode == 0 and "1 episodes, 1 failed episodes" in proc.stdout, proc.stdout
    failures = craft.manifest(tmp_path / "ds")["failures"]
    assert len(failures) == 1 and "ep0/depth/frame_1.npy (frame 1, frame_1.png)" in failures[0]["error"]
    assert len(list(open_dataset(tmp_path / "ds"))) == 1


def test_mcap_32fc1_nan_and_inf_are_rep118_invalid_markers_stored_as_zero():
    """ROS depth images mark no return / too near / too far with NaN / -inf / +inf (REP 118): for
    MCAP logs they are the sensor's own "invalid", stored as 0, unlike a frame folder's files."""
    from types import SimpleNamespace

    from dataengine.sources.mcap.ros_images import depth_from_image

    d = np.array([[1.5, np.nan, -np.inf], [np.inf, -2.0, 0.25]], np.float32)
    msg = SimpleNamespace(encoding="32FC1", is_bigendian=False, height=2, width=3, step=12, data=d.tobytes())
    assert np.array_equal(depth_from_image(msg, "log.mcap /depth frame 0", 0.001),
                          np.array([[1.5, 0, 0], [0, 0, 0.25]], np.float32))
