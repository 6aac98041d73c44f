"""`world-model generate`'s first frame: the image and the optional depth and normals, read and
checked before any model loads, with the readers and conventions of `dataengine annotate`'s
bring-your-own geometry (dataengine/sources/given_geometry.py), so one file means the same in both:

- image: PNG/JPEG/BMP/WebP, its header checked first (sides of at most MAX_IMAGE_SIDE px: a
  20000x20000 PNG bomb is refused before OpenCV allocates it);
- depth: a single-channel 8/16-bit PNG or an .npy [H, W]; stored value x `depth_scale` metres
  (default 0.001: millimetres, annotate's `depth_scale` default; a float .npy in metres needs
  `--depth-scale 1`), 0 = invalid; NaN, inf and negative values are refused. The .npy header's
  shape is checked before the array is read. The model sees depth min-max normalised per clip,
  so the scale changes the metadata, not the sample;
- normals: a 3-channel PNG of (n + 1) / 2 or an .npy [H, W, 3], OpenCV camera axes (facing the
  camera: z < 0), renormalised; non-finite values refused.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from dataengine.api import InputError, given_geometry as G, read_image

DEFAULT_DEPTH_SCALE = 0.001     # metres per stored unit, as annotate's depth_scale


def read_first_frame(image: Path, depth: Path | None = None, normal: Path | None = None,
                     depth_scale: float = DEFAULT_DEPTH_SCALE) -> dict[str, np.ndarray]:
    """{"rgb": uint8 [H, W, 3], and "depth" (metres) / "normal" where given}, all checked."""
    bgr = read_image(image, cv2.IMREAD_COLOR, f"--image {image}")
    if bgr is None:
        raise InputError(f"--image {image}: not a readable image")
    frame = {"rgb": cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)}
    if depth is not None:
        frame["depth"] = _depth(depth, depth_scale)
    if normal is not None:
        where = f"--normal {normal}"
        arr = G.read_array(normal, where, 3)
        if np.issubdtype(arr.dtype, np.floating) and not np.isfinite(arr).all():
            raise InputError(f"{where}: {int((~np.isfinite(arr)).sum())} non-finite values; expected finite "
                             "unit normals [H, W, 3]")
        frame["normal"] = G.normal_vectors(arr, "opencv", where)
    return frame


def _depth(path: Path, scale: float) -> np.ndarray:
    """Metres; NaN, inf, negative values and float32 overflow are refused by annotate's own
    conversion (given_geometry.depth_values), with the row and column named."""
    where = f"--depth {path}"
    return G.depth_values(G.read_array(path, where, 1), "metric", scale, False, None, where)


def frame_item(frame: dict[str, np.ndarray], size: tuple[int, int], key: str) -> dict:
    """The loader-like item of the first frame, resized to the run's (H, W)."""
    H, W = size
    rgb = cv2.resize(frame["rgb"], (W, H), interpolation=cv2.INTER_AREA)
    item = {"rgb": torch.from_numpy(rgb).permute(2, 0, 1)[None], "instruction": "", "embodiment": "",
            "key": key, "depth_kind": "metric"}
    if "depth" in frame:
        d = cv2.resize(frame["depth"].astype(np.float32), (W, H), interpolation=cv2.INTER_NEAREST)
        item["depth"] = torch.from_numpy(d)[None, None]
    if "normal" in frame:
        n = cv2.resize(frame["normal"].astype(np.float32), (W, H), interpolation=cv2.INTER_NEAREST)
        item["normal"] = torch.from_numpy(n).permute(2, 0, 1)[None]
    return item
