"""RGB-DN videos laid out side by side, as TesserAct publishes its outputs (and as
`world-model generate` writes them): [RGB | depth shown as 1 - relative depth, near bright |
normals as (n + 1) / 2 in OpenGL axes], each panel a third of the frame's width (TesserAct's
results: 1920x480, three 640x480 panels).

The source type `rgbdn_video` reads them as episodes; `tesseract` is the same source under the
name of the model whose layout it is (one class, registered twice in pyproject.toml: the layout
is exactly TesserAct's, so there is nothing to preset). A type of its own, so `video` recipes keep
their identity. Conventions are converted to ours (relative depth with 0 = near, normals in the
OpenCV camera frame) and provenance records what they were. `join_rgbdn` / `write_rgbdn_video`
write the layout (the inverse of `split_rgbdn`); `write_tesseract_episode` writes one episode as
TesserAct's inference does (video + sidecar), as `world-model generate --layout tesseract` uses it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..geometry import normals_from_opengl, normals_to_opengl
from .inputs import InputItem
from .real_clip import make_camera_clip
from .video import VideoSource

MIN_NORMAL = 0.5   # panel colours whose (2c - 1) is shorter than this are no normal (black, codec noise)
LAYOUT = "rgb | 1 - relative depth (near bright) | (n + 1) / 2 opengl"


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


def join_rgbdn(rgb: np.ndarray, relative_depth: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """(rgb [T, H, W, 3] uint8, relative depth [T, H, W] in [0, 1] with 0 = near, OpenCV normals
    [T, H, W, 3]) -> uint8 [T, H, 3W, 3] in TesserAct's layout (rounded: split_rgbdn inverts it
    to half a grey level)."""
    near_bright = np.round((1.0 - np.clip(relative_depth, 0, 1)) * 255).astype(np.uint8)
    grey = np.repeat(near_bright[..., None], 3, axis=-1)
    colour = np.round((np.clip(normals_to_opengl(normal), -1, 1) + 1) * 127.5).astype(np.uint8)
    return np.concatenate([rgb.astype(np.uint8), grey, colour], axis=2)


def write_rgbdn_video(path: Path, frames: np.ndarray, fps: float, crf: int = 12) -> Path:
    """H.264 MP4 of side-by-side frames, written under a temporary name and renamed."""
    from ..codecs import encode_h264

    data = encode_h264(frames, fps, crf=crf)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)
    return path


def write_tesseract_episode(folder: Path, episode) -> Path:
    """An episode's first camera as TesserAct's inference writes it: FOLDER/<episode_id>.mp4 (the
    side-by-side H.264 video) and FOLDER/<episode_id>.json, the sidecar that `instruction_file:
    sidecar` reads (instruction, embodiment). Returns the video's path."""
    from ..shards import atomic_write_bytes

    cam = episode.cameras[0]
    if cam.depth is None or cam.normal is None:
        raise InputError(f"episode {episode.episode_id}: TesserAct's layout needs depth and normals")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    sidecar = {"instruction": episode.instruction, "embodiment": episode.embodiment}
    atomic_write_bytes(folder / f"{episode.episode_id}.json", json.dumps(sidecar, indent=1).encode())
    return write_rgbdn_video(folder / f"{episode.episode_id}.mp4",
                             join_rgbdn(cam.rgb, cam.depth, cam.normal), episode.fps)


class RGBDNVideoSource(VideoSource):
    """Side-by-side RGB-DN video files as episodes with RGB, relative depth (0 = near) and normals;
    the parameters of the `video` source (resampling, resize/crop, instructions, intrinsics of one
    panel)."""

    def camera_clip(self, frames: np.ndarray, item: InputItem):
        rgb, depth, normal = split_rgbdn(frames, item.name)
        given = {"name": "rgbdn_side_by_side_video", "file": item.name, "layout": LAYOUT}
        depth_prov = {**given, "params": {"panel": 1, "stored_as": "1 - relative (near bright)",
                                          "kind": "relative"}}
        normal_prov = {**given, "params": {"panel": 2, "stored_as": "(n + 1) / 2", "convention": "opengl",
                                           "converted_to": "opencv"}}
        return make_camera_clip(self.params.camera, rgb, self.params, item.name, depth=depth,
                                depth_kind="relative", depth_provenance=depth_prov, normal=normal,
                                normal_provenance=normal_prov)
