"""Codecs round-trip; depth/normal conversions match hand-computed values and invert."""

from __future__ import annotations

import pytest
import torch

from dataengine.errors import InputError
from world_model.diffusion.codec import PixelUnshuffle
from world_model.diffusion.modality_images import (
    depth_to_image,
    image_to_normals,
    image_to_relative_depth,
    image_to_rgb,
    normals_to_image,
    rgb_to_image,
)


def test_pixel_unshuffle_is_lossless_for_any_frame_count():
    codec = PixelUnshuffle(2)
    video = torch.rand(2, 5, 3, 8, 12) * 2 - 1
    z = codec.encode(video)
    assert z.shape == (2, 5, 12, 4, 6) and torch.equal(codec.decode(z), video)
    assert z[0, 0, :4, 0, 0].tolist() == video[0, 0, 0, :2, :2].flatten().tolist()   # one 2x2 block
    with pytest.raises(InputError, match="not multiples of 2"):
        codec.encode(torch.zeros(1, 1, 3, 7, 8))


def test_metric_depth_by_hand():
    depth = torch.tensor([1.0, 2.0, 3.0, 0.0]).view(1, 1, 1, 2, 2)
    valid = depth > 0
    img = depth_to_image(depth, valid, "metric")
    # near (1 m) -> 1, far (3 m) -> -1, mid -> 0; invalid -> -1 (0 in [0, 1])
    assert img[0, 0, 0].flatten().tolist() == [1.0, 0.0, -1.0, -1.0] and img.shape[2] == 3
    rel = image_to_relative_depth(img)
    assert rel[0, 0, 0].flatten().tolist() == [0.0, 0.5, 1.0, 1.0]


def test_relative_and_disparity_depth():
    r = torch.tensor([0.0, 0.25, 1.0]).view(1, 1, 1, 1, 3)
    ok = torch.ones_like(r, dtype=torch.bool)
    assert depth_to_image(r, ok, "relative")[0, 0, 0, 0].tolist() == [1.0, 0.5, -1.0]
    disp = torch.tensor([4.0, 2.0, 1.0]).view(1, 1, 1, 1, 3)        # large disparity = near
    assert depth_to_image(disp, ok, "disparity")[0, 0, 0, 0].tolist() == [1.0, pytest.approx(-1 / 3), -1.0]
    with pytest.raises(ValueError, match="depth kind"):
        depth_to_image(r, ok, "feet")


def test_normals_to_opengl_axes_and_back():
    n = torch.tensor([0.0, 0.6, -0.8]).view(1, 1, 3, 1, 1)           # OpenCV, facing the camera
    img = normals_to_image(n)
    assert img.flatten().tolist() == pytest.approx([0.0, -0.6, 0.8])  # OpenGL: towards the viewer
    assert torch.allclose(image_to_normals(img * 0.7), n)              # renormalised
    assert image_to_normals(torch.zeros(1, 1, 3, 1, 1)).abs().sum() == 0


def test_rgb_round_trip():
    rgb = torch.arange(0, 256, dtype=torch.uint8).view(1, 1, 1, 16, 16).expand(1, 1, 3, 16, 16)
    assert torch.equal(image_to_rgb(rgb_to_image(rgb)), rgb)
