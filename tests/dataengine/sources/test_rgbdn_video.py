"""Side-by-side RGB-DN videos (TesserAct's published layout) read as RGB, relative depth and normals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dataengine import open_dataset
from dataengine.build import build
from dataengine.errors import InputError
from dataengine.geometry import normals_to_opengl
from dataengine.recipe import parse_recipe
from dataengine.sources.rgbdn_video import split_rgbdn

from .real_media import write_video_pyav


def _panels(T=9, H=32, W=32):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (T, H, W, 3), dtype=np.uint8)
    rel = np.tile(np.linspace(0, 1, W, dtype=np.float32), (T, H, 1))          # near on the left
    n = np.zeros((T, H, W, 3), np.float32)
    n[..., 0], n[..., 2] = 0.6, -0.8                                          # OpenCV, facing the camera
    depth_panel = np.repeat(((1 - rel) * 255).round().astype(np.uint8)[..., None], 3, axis=-1)
    normal_panel = ((normals_to_opengl(n) + 1) * 127.5).round().astype(np.uint8)
    return np.concatenate([rgb, depth_panel, normal_panel], axis=2), rgb, rel, n


def test_split_by_hand():
    frames, rgb, rel, n = _panels()
    got_rgb, got_rel, got_n = split_rgbdn(frames, "x.mp4")
    assert np.array_equal(got_rgb, rgb)
    assert np.abs(got_rel - rel).max() <= 0.5 / 255 + 1e-6
    assert np.abs(got_n - n).max() < 0.01
    with pytest.raises(InputError, match="not three panels"):
        split_rgbdn(frames[:, :, :-1], "x.mp4")


def test_a_side_by_side_video_builds_with_relative_depth_and_normals(tmp_path):
    frames, rgb, rel, n = _panels()
    videos = tmp_path / "videos"
    videos.mkdir()
    write_video_pyav(videos / "result.mp4", frames)
    recipe = parse_recipe({"name": "tess", "seed": 0, "splits": {"train": 1.0}, "executor": {"workers": 0},
                           "sources": [{"name": "t", "type": "rgbdn_video", "params": {
                               "paths": [str(videos)], "instruction": "pick up the apple"}}]})
    build(recipe, tmp_path / "ds", progress=False)
    item = next(iter(open_dataset(tmp_path / "ds")))
    assert item["depth_kind"] == "relative" and item["rgb"].shape == (9, 3, 32, 32)
    depth = item["depth"][:, 0].numpy()
    assert np.abs(depth - rel).mean() < 0.03                                   # through H.264
    normal = item["normal"].permute(0, 2, 3, 1).numpy()
    cos = np.clip((normal * n).sum(-1), -1, 1)
    assert np.degrees(np.arccos(cos)).mean() < 5.0
    meta = json.loads(next(iter(open_dataset(tmp_path / "ds", with_meta=True)))["meta"])
    assert meta["provenance"]["estimators"]["depth"]["name"] == "rgbdn_side_by_side_video"
