"""RGB-DN videos laid out side by side, as TesserAct publishes its outputs (and as
`world-model generate` previews them): [RGB | depth shown as 1 - relative depth, near bright |
normals as (n + 1) / 2 in OpenGL axes], each panel a third of the frame's width. The source type
`rgbdn_video` reads them as episodes (a type of its own, so `video` recipes keep their identity).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..geometry import normals_from_opengl
from .inputs import InputItem
from .real_clip import make_camera_clip
from .video import VideoSource

MIN_NORMAL = 0.5   # panel colours whose (2c - 1) is shorter than this are no normal (black, codec noise)


def split_rgbdn(frames: np.ndarray, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """uint8 [T, H, 3W, 3] -> (rgb [T, H, W, 3] uint8, relative depth [T, H, W] float32 in [0, 1]
    with 0 = near, normals [T, H, W, 3] float32 unit in the OpenCV camera frame, 0 = none)."""
    T, H, W3 = frames.shape[:3]
    if W3 % 3:
        raise InputError(f"{where}: frames are {W3} px wide, not three panels (RGB | depth | normals)")
    W = W3 // 3
    rgb = np.ascontiguousarray(frames[:, :, :W])
    near_bright = frames[:, :, W:2 * W].astype(np.float32).mean(axis=-1) / 255.0
    depth = (1.0 - near_bright).astype(np.float32)
    n = frames[:, :, 2 * W:].astype(np.float32) / 127.5 - 1.0
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.where(norm > MIN_NORMAL, n / np.maximum(norm, 1e-8), 0.0)
    return rgb, depth, normals_from_opengl(n).astype(np.float32)


class RGBDNVideoSource(VideoSource):
    """Side-by-side RGB-DN video files as episodes with RGB, relative depth (0 = near) and normals;
    the parameters of the `video` source (resampling, resize/crop, instructions, intrinsics)."""

    def camera_clip(self, frames: np.ndarray, item: InputItem):
        rgb, depth, normal = split_rgbdn(frames, item.name)
        given = {"name": "rgbdn_side_by_side_video", "file": item.name}
        return make_camera_clip(self.params.camera, rgb, self.params, item.name, depth=depth,
                                depth_kind="relative", depth_provenance=given, normal=normal,
                                normal_provenance=given)
