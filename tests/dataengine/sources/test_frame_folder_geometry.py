"""Bring your own depth and normals: frame folders with depth of every kind and normal images in
either axis convention, built into a dataset and read back (real files, real builds)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from dataengine import open_dataset
from dataengine.build import build
from dataengine.errors import InputError
from dataengine.geometry import normals_to_opengl
from dataengine.recipe import parse_recipe
from dataengine.sources import make_source

from .real_media import sliding_frames, write_frame_folder

T, H, W = 3, 16, 24


def _normals() -> np.ndarray:
    """OpenCV unit normals facing the camera, varying across the image."""
    x = np.linspace(-0.5, 0.5, W, dtype=np.float32)[None, :].repeat(H, 0)
    n = np.stack([x, np.full_like(x, 0.2), -np.ones_like(x)], -1)
    return np.tile((n / np.linalg.norm(n, axis=-1, keepdims=True))[None], (T, 1, 1, 1))


def _ramp() -> np.ndarray:
    """[T, H, W] in [0, 1] with exact zeros in the first column (the nearest value)."""
    return np.tile(np.linspace(0, 1, W, dtype=np.float32)[None, None], (T, H, 1))


def _folder(tmp_path, depth=None, normals=None, depth_ext=".png", normal_ext=".png"):
    ep = write_frame_folder(tmp_path / "frames" / "ep0", sliding_frames(T, height=H, width=W))
    for t in range(T):
        if depth is not None:
            (ep / "depth").mkdir(exist_ok=True)
            _write(ep / "depth" / f"frame_{t}{depth_ext}", depth[t])
        if normals is not None:
            (ep / "normals").mkdir(exist_ok=True)
            _write(ep / "normals" / f"frame_{t}{normal_ext}", normals[t])
    return ep


def _write(path, arr):
    if path.suffix == ".npy":
        np.save(path, arr)
    else:
        cv2.imwrite(str(path), cv2.cvtColor(arr, cv2.COLOR_RGB2BGR) if arr.ndim == 3 else arr)


def _build_one(tmp_path, **params):
    recipe = parse_recipe({"name": "byo", "seed": 0, "splits": {"train": 1.0}, "executor": {"workers": 0},
                           "sources": [{"name": "f", "type": "frame_folder", "params": {
                               "paths": [str(tmp_path / "frames")], **params}}]})
    build(recipe, tmp_path / "ds", progress=False)
    item = next(iter(open_dataset(tmp_path / "ds", with_meta=True)))
    return item, json.loads(item["meta"])["provenance"]["estimators"]


@pytest.mark.parametrize("kind", ["metric", "relative", "disparity"])
def test_each_depth_kind_keeps_its_values_and_only_metric_zero_is_invalid(tmp_path, kind):
    values = (_ramp() * 1000).astype(np.uint16) if kind == "metric" else (_ramp() * 65535).astype(np.uint16)
    _folder(tmp_path, depth=values)
    item, prov = _build_one(tmp_path, depth_subfolder="depth", depth_kind=kind)
    assert item["depth_kind"] == kind
    depth = item["depth"][:, 0].numpy()
    expected = values * 0.001 if kind == "metric" else values / 65535.0
    assert np.allclose(depth, expected, atol=1e-4)
    if kind == "metric":
        assert "depth_valid" not in item and (depth[..., 0] == 0).all()     # 0 m: no measurement
        assert prov["depth"]["name"] == "sensor"
    else:
        assert item["depth_valid"].all()                                   # 0 is the nearest value
        assert prov["depth"]["name"] == "given" and prov["depth"]["params"]["kind"] == kind


def test_tesseract_style_inverted_8bit_relative_depth_and_a_known_metric_map(tmp_path):
    rel = _ramp()
    _folder(tmp_path, depth=((1 - rel) * 255).round().astype(np.uint8))       # near bright
    src = make_source("frame_folder", "f", {"paths": [str(tmp_path / "frames")], "depth_subfolder": "depth",
                                            "depth_kind": "relative", "depth_invert": True})
    cam = src.episode(0, 0).cameras[0]
    assert cam.depth_kind == "relative" and np.abs(cam.depth - rel).max() <= 0.5 / 255 + 1e-6
    assert cam.provenance["depth"]["params"]["stored_as"] == "1 - relative (near bright)"
    metric = make_source("frame_folder", "f", {"paths": [str(tmp_path / "frames")], "depth_subfolder": "depth",
                                               "depth_kind": "relative", "depth_invert": True,
                                               "depth_to_metric": [1.5, 0.5]}).episode(0, 0).cameras[0]
    assert metric.depth_kind == "metric" and np.abs(metric.depth - (0.5 + 1.5 * rel)).max() < 0.01
    assert metric.provenance["depth"]["params"]["to_metric"]["scale"] == 1.5


def test_disparity_with_a_known_map_becomes_metric_depth(tmp_path):
    disp = np.full((T, H, W), 0.5, np.float32)
    disp[:, :, 0] = 0                                                        # infinitely far: invalid
    _folder(tmp_path, depth=disp, depth_ext=".npy")
    cam = make_source("frame_folder", "f", {"paths": [str(tmp_path / "frames")], "depth_subfolder": "depth",
                                            "depth_kind": "disparity", "depth_to_metric": [2.0, 0.0]}
                      ).episode(0, 0).cameras[0]
    assert cam.depth_kind == "metric" and np.allclose(cam.depth[..., 1:], 1.0)
    assert (cam.depth[..., 0] == 0).all()


@pytest.mark.parametrize("convention,bits", [("opengl", 8), ("opencv", 16), ("opengl", "npy")])
def test_normal_images_in_either_convention_come_out_in_opencv_axes(tmp_path, convention, bits):
    n = _normals()
    stored = normals_to_opengl(n) if convention == "opengl" else n
    if bits == "npy":
        _folder(tmp_path, normals=stored, normal_ext=".npy")
    else:
        top = 255 if bits == 8 else 65535
        encoded = ((stored + 1) / 2 * top).round().astype(np.uint8 if bits == 8 else np.uint16)
        _folder(tmp_path, normals=encoded)
    item, prov = _build_one(tmp_path, normal_subfolder="normals", normal_convention=convention)
    got = item["normal"].permute(0, 2, 3, 1).numpy()
    angle = np.degrees(np.arccos(np.clip((got * n).sum(-1), -1, 1)))
    assert angle.max() < 1.0
    assert prov["normal"]["params"]["convention"] == convention


def test_normals_in_the_wrong_convention_are_refused_with_the_fix_named(tmp_path):
    encoded = ((normals_to_opengl(_normals()) + 1) * 127.5).round().astype(np.uint8)
    _folder(tmp_path, normals=encoded)
    src = make_source("frame_folder", "f", {"paths": [str(tmp_path / "frames")], "normal_subfolder": "normals"})
    with pytest.raises(InputError, match=r"normals/frame_0.png .*face away.*normal_convention: opengl"):
        src.episode(0, 0)


def test_geometry_is_checked_against_the_colour_frames(tmp_path):
    ep = _folder(tmp_path, depth=(_ramp() * 255).astype(np.uint8))
    params = {"paths": [str(tmp_path / "frames")], "depth_subfolder": "depth", "depth_kind": "relative"}
    (ep / "depth" / "frame_2.png").unlink()
    with pytest.raises(InputError, match=r"2 depth files for 3 colour frames; frame frame_2.png has no"):
        make_source("frame_folder", "f", params).episode(0, 0)
    cv2.imwrite(str(ep / "depth" / "frame_2.png"), np.zeros((H, W + 1), np.uint8))
    with pytest.raises(InputError, match=r"depth/frame_2.png \(frame 2.*depth is 25x16, colour is 24x16"):
        make_source("frame_folder", "f", params).episode(0, 0)
    cv2.imwrite(str(ep / "depth" / "frame_2.png"), np.zeros((H, W), np.uint8))
    cv2.imwrite(str(ep / "depth" / "frame_9.png"), np.zeros((H, W), np.uint8))
    with pytest.raises(InputError, match=r"1 depth files match no colour frame \(first: frame_9.png\)"):
        make_source("frame_folder", "f", params).episode(0, 0)
    (ep / "depth" / "frame_9.png").unlink()
    np.save(ep / "depth" / "frame_1.npy", np.full((H, W), 3.0))
    (ep / "depth" / "frame_1.png").unlink()
    with pytest.raises(InputError, match=r"frame_1.npy.*relative depth spans \[3, 3\], expected \[0, 1\]"):
        make_source("frame_folder", "f", params).episode(0, 0)


def test_new_options_leave_existing_recipes_hash_alone():
    """Options at their defaults stay out of the resolved recipe (its hash is the build's identity)."""
    base = {"name": "r", "seed": 0, "sources": [{"name": "f", "type": "frame_folder",
                                                  "params": {"paths": ["x"], "depth_subfolder": "d"}}]}
    plain = parse_recipe(base)
    assert "depth_kind" not in plain.sources[0].params and "normal_convention" not in plain.sources[0].params
    same = parse_recipe({**base, "sources": [{**base["sources"][0], "params": {
        "paths": ["x"], "depth_subfolder": "d", "depth_kind": "metric", "normal_convention": "opencv"}}]})
    assert same.content_hash() == plain.content_hash()
    other = parse_recipe({**base, "sources": [{**base["sources"][0], "params": {
        "paths": ["x"], "depth_subfolder": "d", "depth_kind": "relative"}}]})
    assert other.content_hash() != plain.content_hash()
    assert parse_recipe(__import__("yaml").safe_load(other.to_yaml())).content_hash() == other.content_hash()


@pytest.mark.parametrize("kind", ["relative", "disparity"])
def test_brought_depth_keeps_its_zeros_through_lerobot_and_back(tmp_path, kind):
    """The lerobot source passes no mask for non-metric depth: 0 must stay a value there too."""
    from dataengine.cli import main

    _folder(tmp_path, depth=(_ramp() * 65535).astype(np.uint16))
    _build_one(tmp_path, depth_subfolder="depth", depth_kind=kind)
    assert main(["export", str(tmp_path / "ds"), "--to", "lerobot", str(tmp_path / "lr")]) == 0
    cam = make_source("lerobot", "lr", {"root": str(tmp_path / "lr")}).episode(0, 0).cameras[0]
    assert cam.depth_kind == kind and np.allclose(cam.depth, _ramp(), atol=1e-4)
    recipe = parse_recipe({"name": "lr", "seed": 0, "splits": {"train": 1.0}, "executor": {"workers": 0},
                           "sources": [{"name": "lr", "type": "lerobot", "params": {"root": str(tmp_path / "lr")}}]})
    build(recipe, tmp_path / "back", progress=False)
    item = next(iter(open_dataset(tmp_path / "back")))
    assert item["depth_kind"] == kind and item["depth_valid"].all()
    assert np.abs(item["depth"][:, 0, :, 0].numpy()).max() < 1e-4
