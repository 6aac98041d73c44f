"""`dataengine annotate` tells the truth: per-modality counts and origins at the end, skipped
modalities with the way to get them, weights checked before any work, and a build that stops
before its first task leaves nothing that blocks a rerun with other options. Plug-in depth of
every kind without a valid mask keeps its values."""

from __future__ import annotations

import numpy as np
import pytest

from dataengine import open_dataset, plugins
from dataengine.cli import main
from tests.dataengine.sources.real_media import plane_depth_mm, sliding_frames, write_frame_folder, write_video_pyav

ARGS = ("--workers", "0", "--quiet")


@pytest.fixture
def mixed(tmp_path):
    """A video (no depth) and a frame folder with millimetre depth."""
    (tmp_path / "in").mkdir()
    write_video_pyav(tmp_path / "in" / "a.mp4", sliding_frames(4, seed=1))
    write_frame_folder(tmp_path / "in" / "frames" / "ep0", sliding_frames(3), plane_depth_mm(3))
    return tmp_path / "in"


def test_the_summary_counts_each_modality_and_says_how_to_get_what_was_skipped(tmp_path, mixed, capsys):
    assert main(["annotate", str(mixed / "a.mp4"), str(mixed / "frames"), "--depth-folder", "depth",
                 "--out", str(tmp_path / "ds"), *ARGS]) == 0
    out = capsys.readouterr().out
    assert "  depth: 1/2 episodes (sensor); skipped on 1/2 episodes (no sensor depth; give --depth " \
           "depth_anything --set depth.weights=DIR" in out
    assert "  normals: 1/2 episodes (from_depth); skipped on 1/2 episodes (no metric depth" in out
    assert "  flow: 2/2 episodes (opencv_dis)" in out


def test_brought_normals_and_relative_depth_are_reported_as_given(tmp_path, mixed, capsys):
    ep = mixed / "frames" / "ep0"
    (ep / "normals").mkdir()
    for t in range(3):
        (ep / "depth" / f"frame_{t}.png").unlink()
        np.save(ep / "depth" / f"frame_{t}.npy", np.full((32, 48), 0.5, np.float32))
        np.save(ep / "normals" / f"frame_{t}.npy", np.tile(np.float32([0, 0, 1]), (32, 48, 1)))  # OpenGL
    assert main(["annotate", str(mixed / "frames"), "--depth-folder", "depth", "--depth-kind", "relative",
                 "--normals-folder", "normals", "--normals-convention", "opengl", "--flow", "none",
                 "--out", str(tmp_path / "ds"), *ARGS]) == 0
    out = capsys.readouterr().out
    assert "depth: 1/1 episodes (given)" in out and "normals: 1/1 episodes (given)" in out
    assert "flow: skipped on 1/1 episodes (left out: --flow none)" in out
    item = next(iter(open_dataset(tmp_path / "ds")))
    assert item["depth_kind"] == "relative" and np.allclose(item["normal"][:, 2].numpy(), -1)


def test_a_bad_weights_folder_stops_before_any_work_and_a_rerun_is_not_blocked(tmp_path, mixed, capsys):
    out = tmp_path / "ds"
    weights = tmp_path / "da"
    weights.mkdir()
    (weights / "config.json").write_text("{}")
    args = ["annotate", str(mixed / "a.mp4"), "--out", str(out), *ARGS]
    assert main([*args, "--depth", "depth_anything", "--set", f"depth.weights={weights}"]) == 2
    err = capsys.readouterr().err
    assert f"{weights / 'preprocessor_config.json'} is missing" in err
    assert "expected in" in err and "config.json, preprocessor_config.json" in err and "model.safetensors" in err
    assert not out.exists()
    assert main([*args, "--depth", "none"]) == 0


def test_a_build_stopped_before_its_first_task_leaves_nothing_behind(tmp_path, mixed, capsys):
    (mixed / "broken.mp4").write_bytes(b"")
    out = tmp_path / "ds"
    assert main(["annotate", str(mixed / "broken.mp4"), "--out", str(out), *ARGS]) == 2
    assert "broken.mp4: empty file" in capsys.readouterr().err and not out.exists()
    out.mkdir()                                                   # the user's own empty folder stays
    assert main(["annotate", str(mixed / "broken.mp4"), "--out", str(out), *ARGS]) == 2
    assert out.is_dir() and not any(out.iterdir())
    assert main(["annotate", str(mixed / "a.mp4"), "--out", str(out), "--flow", "none", *ARGS]) == 0


@pytest.mark.parametrize("kind", ["metric", "relative", "disparity"])
def test_plugin_depth_without_a_mask_keeps_zero_only_where_the_kind_allows(tmp_path, mixed, monkeypatch, kind):
    monkeypatch.setenv(plugins.ENV_VAR,
                       "depth_estimator:kind_depth=tests.dataengine.annotators.kind_estimator:KindDepth")
    assert main(["annotate", str(mixed / "a.mp4"), "--out", str(tmp_path / "ds"), "--depth", "kind_depth",
                 "--set", f"depth.kind={kind}", "--normals", "none", "--flow", "none", *ARGS]) == 0
    item = next(iter(open_dataset(tmp_path / "ds")))
    depth = item["depth"][:, 0].numpy()
    assert item["depth_kind"] == kind and np.allclose(depth[..., -1], 1.0, atol=1e-4)
    assert np.abs(depth[..., 0]).max() < 1e-4
    if kind == "metric":
        assert "depth_valid" not in item                          # metric: 0 is no measurement
    else:
        assert item["depth_valid"].all()                          # 0 is the nearest value
