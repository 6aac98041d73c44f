"""Turning decoded real frames (plus optional sensor depth) into an Episode: the part the video,
frame-folder and MCAP sources share. Unknown camera poses are identity; unknown K is assumed
from the recipe's field of view, and `extra.intrinsics` says so."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..episode import CameraClip, Episode
from ..errors import InputError
from .resample import FrameOptions, default_intrinsics, resize_and_crop


def make_camera_clip(name: str, rgb: np.ndarray, opts: FrameOptions, where: str,
                     depth: np.ndarray | None = None, K: np.ndarray | None = None,
                     depth_provenance: dict | None = None, depth_kind: str = "metric",
                     normal: np.ndarray | None = None, normal_provenance: dict | None = None
                     ) -> tuple[CameraClip, str]:
    """A CameraClip after resize/crop; returns it and the note on where K came from. Metric depth
    marks invalid pixels with 0; relative and disparity depth are valid everywhere they are finite."""
    T, H, W = rgb.shape[:3]
    note = "camera info"
    if K is None:
        K, note = default_intrinsics(W, H, opts)
    arrays: dict[str, np.ndarray] = {"rgb": rgb}
    for key, arr, tail in (("depth", depth, ()), ("normal", normal, (3,))):
        if arr is not None:
            if arr.shape != (T, H, W, *tail):
                raise InputError(f"{where}: {key} frames are {arr.shape[1:3]} but colour frames are "
                                 f"{(H, W)} (mismatched frame sizes)")
            arrays[key] = arr.astype(np.float32)
    arrays, K = resize_and_crop(arrays, K, opts, where)
    clip = CameraClip(name=name, rgb=np.ascontiguousarray(arrays["rgb"]), K=K,
                      T_world_cam=np.tile(np.eye(4), (T, 1, 1)))
    if depth is not None:
        d = arrays["depth"]
        if depth_kind == "metric":
            clip.depth = np.where(np.isfinite(d) & (d > 0), d, 0).astype(np.float32)
        else:
            clip.depth, clip.valid = np.where(np.isfinite(d), d, 0).astype(np.float32), np.isfinite(d)
        clip.depth_kind = depth_kind
        clip.provenance["depth"] = depth_provenance or {"name": "sensor"}
    if normal is not None:
        clip.normal = np.ascontiguousarray(arrays["normal"])
        clip.provenance["normal"] = normal_provenance or {"name": "given"}
    return clip, note


def make_episode(source: str, index: int, seed: int, fps: float, instruction: str, embodiment: str,
                 clip: CameraClip, extra: dict[str, Any], state=None, state_names=()) -> Episode:
    return Episode(episode_id=f"{source}-{index:06d}", source=source, seed=seed, fps=fps,
                   instruction=instruction, embodiment=embodiment, cameras=[clip],
                   state=state, state_names=list(state_names), extra=extra)
