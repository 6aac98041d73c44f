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


def test_depth_curve_by_hand_and_inverse():
    from world_model.diffusion.modality_images import curve_depth_image, uncurve_depth_image

    img = torch.tensor([1.0, 0.5, -1.0])          # relative depth 0, 0.25, 1 (near = 1)
    # k = 9, r = 0.25: u = 10 * 0.25 / (1 + 2.25) = 10 / 13, image 1 - 20 / 13 = -7 / 13
    assert curve_depth_image(img, 9).tolist() == pytest.approx([1.0, -7 / 13, -1.0])
    assert torch.allclose(uncurve_depth_image(curve_depth_image(img, 9), 9), img, atol=1e-6)
    assert torch.equal(curve_depth_image(img, 0), img) and torch.equal(uncurve_depth_image(img, 0), img)
    # inverse depth of a 1 m .. 10 m clip: 4 m is r = 1/3, its disparity 0.25 is u = (1 - 0.25) / 0.9
    four = 1 - 2 / 3
    assert float((1 - curve_depth_image(torch.tensor(four), 9)) / 2) == pytest.approx(0.75 / 0.9)
    assert uncurve_depth_image(torch.tensor([1.5, -3.0]), 9).tolist() == [1.0, -1.0]   # clamped


def test_a_curved_codec_describes_itself_and_round_trips_through_batches():
    from world_model.diffusion import batches
    from world_model.diffusion.codec import make_codec

    assert PixelUnshuffle(2).describe() == {"name": "pixel_unshuffle", "factor": 2}   # older runs' form
    curved = make_codec({"name": "pixel_unshuffle", "factor": 2, "depth_curve": 9})
    assert curved.describe() == {"name": "pixel_unshuffle", "factor": 2, "depth_curve": 9.0}
    imgs = torch.rand(1, 3, 9, 4, 4) * 2 - 1
    z, z_linear = batches.encode(curved, imgs), batches.encode(PixelUnshuffle(2), imgs)
    assert torch.equal(z[:, :, :12], z_linear[:, :, :12]) and torch.equal(z[:, :, 24:], z_linear[:, :, 24:])
    assert not torch.allclose(z[:, :, 12:24], z_linear[:, :, 12:24])              # only depth is bent
    assert torch.allclose(batches.decode(curved, z), imgs, atol=1e-5)
    with pytest.raises(InputError, match="depth_curve"):
        PixelUnshuffle(2, -1.0)
