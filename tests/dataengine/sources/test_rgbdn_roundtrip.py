"""TesserAct's layout both ways: frames written as `world-model generate --layout tesseract` writes
them (join_rgbdn + write_rgbdn_video, H.264) come back through the `tesseract` source with the same
geometry, to codec tolerance, and provenance names the conventions converted."""

from __future__ import annotations

import json

import numpy as np

from dataengine import open_dataset
from dataengine.build import build
from dataengine.recipe import parse_recipe
from dataengine.sources.rgbdn_video import join_rgbdn, split_rgbdn, write_rgbdn_video, write_tesseract_episode

from .real_media import sliding_frames

T, H, W = 5, 24, 32


def _geometry():
    v, u = np.mgrid[0:H, 0:W].astype(np.float32)
    rel = np.tile((0.2 + 0.6 * (u / W) * (0.5 + 0.5 * v / H))[None], (T, 1, 1))
    rel[:, :, :3] = 0.0                                                      # the nearest value
    n = np.stack([(u - W / 2) / W, (v - H / 2) / H * 0.5, -np.ones_like(u)], -1)
    n = np.tile((n / np.linalg.norm(n, axis=-1, keepdims=True))[None], (T, 1, 1, 1))
    return sliding_frames(T, height=H, width=W), rel.astype(np.float32), n.astype(np.float32)


def _angles(a, b):
    return np.degrees(np.arccos(np.clip((a * b).sum(-1), -1, 1)))


def test_join_is_the_inverse_of_split():
    rgb, rel, n = _geometry()
    frames = join_rgbdn(rgb, rel, n)
    assert frames.shape == (T, H, 3 * W, 3) and frames.dtype == np.uint8
    got_rgb, got_rel, got_n = split_rgbdn(frames, "x")
    assert np.array_equal(got_rgb, rgb)
    assert np.abs(got_rel - rel).max() <= 0.5 / 255 + 1e-6
    assert _angles(got_n, n).max() < 0.5


def test_a_written_tesseract_video_reads_back_through_the_tesseract_source(tmp_path):
    rgb, rel, n = _geometry()
    (tmp_path / "videos").mkdir()
    write_rgbdn_video(tmp_path / "videos" / "gen.mp4", join_rgbdn(rgb, rel, n), fps=8.0)
    assert [p.name for p in (tmp_path / "videos").iterdir()] == ["gen.mp4"]      # no temporary left
    recipe = parse_recipe({"name": "tess", "seed": 0, "splits": {"train": 1.0}, "executor": {"workers": 0},
                           "sources": [{"name": "t", "type": "tesseract", "params": {
                               "paths": [str(tmp_path / "videos")], "instruction": "open the drawer"}}]})
    build(recipe, tmp_path / "ds", progress=False)
    item = next(iter(open_dataset(tmp_path / "ds", with_meta=True)))
    assert item["depth_kind"] == "relative" and item["depth_valid"].all()
    assert np.abs(item["depth"][:, 0].numpy() - rel).mean() < 0.01                 # through H.264
    assert np.median(_angles(item["normal"].permute(0, 2, 3, 1).numpy(), n)) < 2.0
    # 4:2:0 chroma on a noise texture this small costs ~8 grey levels (another texture: ~42)
    assert np.abs(item["rgb"].permute(0, 2, 3, 1).numpy().astype(float) - rgb).mean() < 10
    prov = json.loads(item["meta"])["provenance"]["estimators"]
    assert prov["depth"]["params"]["stored_as"] == "1 - relative (near bright)"
    assert prov["normal"]["params"]["convention"] == "opengl"
    assert prov["normal"]["params"]["converted_to"] == "opencv"


def test_generate_layout_tesseract_reads_back_through_annotate(tmp_path, capsys):
    """generate's writer (`--layout tesseract`: write_tesseract_episode) -> `dataengine annotate
    --layout tesseract`; no temporary file is left beside the video and its sidecar."""
    from dataengine.cli import main
    from dataengine.episode import CameraClip, Episode
    from dataengine.geometry import intrinsics_from_fov

    rgb, rel, n = _geometry()
    cam = CameraClip("generated", rgb, intrinsics_from_fov(W, H, 60), np.tile(np.eye(4), (T, 1, 1)),
                     depth=rel, depth_kind="relative", normal=n)
    video = write_tesseract_episode(tmp_path / "tess", Episode("gen-first", "generated", 0, 8.0, "push the ball",
                                                               "franka_panda", [cam]))
    assert sorted(p.name for p in (tmp_path / "tess").iterdir()) == ["gen-first.json", "gen-first.mp4"]
    assert video == tmp_path / "tess" / "gen-first.mp4"
    assert main(["annotate", str(tmp_path / "tess"), "--layout", "tesseract", "--instruction-file", "sidecar",
                 "--out", str(tmp_path / "ds"), "--workers", "0", "--quiet"]) == 0
    assert "depth: 1/1 episodes (rgbdn_side_by_side_video)" in capsys.readouterr().out
    item = next(iter(open_dataset(tmp_path / "ds")))
    assert item["instruction"] == "push the ball" and item["embodiment"] == "franka_panda"
    assert np.abs(item["depth"][:, 0].numpy() - rel).mean() < 0.01
    assert np.median(_angles(item["normal"].permute(0, 2, 3, 1).numpy(), n)) < 2.0


def test_tesseract_episode_without_normals_is_refused_before_writing(tmp_path):
    import pytest

    from dataengine.episode import CameraClip, Episode
    from dataengine.errors import InputError
    from dataengine.geometry import intrinsics_from_fov

    rgb, rel, _ = _geometry()
    cam = CameraClip("generated", rgb, intrinsics_from_fov(W, H, 60), np.tile(np.eye(4), (T, 1, 1)),
                     depth=rel, depth_kind="relative")
    with pytest.raises(InputError, match="gen-rgb: TesserAct's layout needs depth and normals"):
        write_tesseract_episode(tmp_path / "tess", Episode("gen-rgb", "generated", 0, 8.0, "x", "franka_panda", [cam]))
    assert not (tmp_path / "tess").exists()
