"""Depth and normals as the model's 3-channel images in [-1, 1], and back (released conventions).

- Depth: per clip normalised to [0, 1] with near = 1 (TesserAct's generated depth is 1 - relative
  depth), repeated to 3 channels. Metric depth: 1 - (d - min) / (max - min) over valid pixels;
  `relative` (0 = near): 1 - r; `disparity` (large = near): (x - min) / (max - min). The inverse
  gives relative depth (0 = near), the mean of the three channels.
- Normals: the dataset's OpenCV camera frame (x right, y down, z forward, facing the camera) to the
  released OpenGL axes (x right, y up, z towards the viewer): (x, y, z) -> (x, -y, -z); the model's
  image is (n + 1) / 2 mapped to [-1, 1], i.e. n itself. Invalid pixels are 0.
- A depth curve k >= 0 (a codec's, codec.py) bends the depth image for the latents only:
  relative depth r (0 = near) -> u = (k + 1) r / (1 + k r), inverse depth normalised to [0, 1] for
  a clip whose far end is k + 1 times its near end; k = 0 is the identity. Per pixel, so it needs
  no clip's range to undo: r = u / (k + 1 - k u).
- A mask per sample and modality says what was given, so clips without normals or depth still
  train the rest (the loss ignores what is absent).
"""

from __future__ import annotations

import torch

FLIP = torch.tensor([1.0, -1.0, -1.0])


def depth_to_image(depth: torch.Tensor, valid: torch.Tensor, kind: str) -> torch.Tensor:
    """depth [B, T, 1, H, W], valid bool same shape -> [B, T, 3, H, W] in [-1, 1] (near = 1)."""
    if kind not in ("metric", "relative", "disparity"):
        raise ValueError(f"depth kind must be metric, relative or disparity, got {kind!r}")
    d = depth.float()
    if kind == "relative":
        near1 = 1 - d.clamp(0, 1)
    else:
        big = torch.finfo(d.dtype).max
        lo = torch.where(valid, d, big).amin(dim=(1, 2, 3, 4), keepdim=True)
        hi = torch.where(valid, d, -big).amax(dim=(1, 2, 3, 4), keepdim=True)
        unit = (d - lo) / (hi - lo).clamp_min(1e-8)
        near1 = unit if kind == "disparity" else 1 - unit
    img = torch.where(valid, near1, torch.zeros_like(near1)) * 2 - 1
    return img.expand(-1, -1, 3, -1, -1)


def image_to_relative_depth(img: torch.Tensor) -> torch.Tensor:
    """[B, T, 3, H, W] in [-1, 1] -> relative depth [B, T, 1, H, W] in [0, 1], 0 = near."""
    near1 = (img.mean(dim=2, keepdim=True) + 1) / 2
    return 1 - near1.clamp(0, 1)


def curve_depth_image(img: torch.Tensor, k: float) -> torch.Tensor:
    """A depth image in [-1, 1] (near = 1) -> the curved image the latents hold (near = 1)."""
    if k == 0:
        return img
    r = ((1 - img) / 2).clamp(0, 1)
    return 1 - 2 * (k + 1) * r / (1 + k * r)


def uncurve_depth_image(img: torch.Tensor, k: float) -> torch.Tensor:
    """curve_depth_image's inverse (values outside [-1, 1] clamped first)."""
    if k == 0:
        return img
    u = ((1 - img) / 2).clamp(0, 1)
    return 1 - 2 * u / (k + 1 - k * u)


def normals_to_image(normal: torch.Tensor) -> torch.Tensor:
    """OpenCV camera-frame normals [B, T, 3, H, W] -> the model's OpenGL-axes image (0 = invalid)."""
    return normal.float() * FLIP.to(normal.device).view(1, 1, 3, 1, 1)


def image_to_normals(img: torch.Tensor) -> torch.Tensor:
    """The model's image -> unit OpenCV camera-frame normals (renormalised; 0 where ~0)."""
    n = img.float() * FLIP.to(img.device).view(1, 1, 3, 1, 1)
    norm = n.norm(dim=2, keepdim=True)
    return torch.where(norm > 0.5, n / norm.clamp_min(1e-8), torch.zeros_like(n))


def rgb_to_image(rgb: torch.Tensor) -> torch.Tensor:
    """uint8 [B, T, 3, H, W] -> float in [-1, 1]."""
    return rgb.float() / 127.5 - 1


def image_to_rgb(img: torch.Tensor) -> torch.Tensor:
    return ((img.clamp(-1, 1) + 1) * 127.5).round().to(torch.uint8)
