"""Video files (mp4, avi, mkv, webm, ...) as episodes: one file = one episode of one camera.

Decoded through PyAV (default when installed) or OpenCV; frames are resampled to a frame count or
rate, resized and centre-cropped (sources/resample.py). Real videos carry no intrinsics: K is
assumed from `fov_deg` (or given as `intrinsics`) and camera poses are identity.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from .inputs import VIDEO_EXTENSIONS, InputItem, expand_files
from .instructions import InstructionOptions, lookup_instruction
from .real_clip import make_camera_clip, make_episode
from .resample import FrameOptions, select_indices
from .video_decode import decode_video


class VideoSource:
    class Params(FrameOptions, InstructionOptions):
        paths: list[str] = Field(min_length=1, description="video files, folders or glob patterns")
        extensions: list[str] = list(VIDEO_EXTENSIONS)
        backend: Literal["auto", "pyav", "opencv"] = "auto"
        camera: str = Field("main", pattern=r"^[A-Za-z0-9_\-]+$")

    def __init__(self, params: "VideoSource.Params", name: str):
        self.params, self.name = params, name
        self._items: list[InputItem] | None = None

    def items(self) -> list[InputItem]:
        if self._items is None:
            exts = tuple(e.lower() if e.startswith(".") else f".{e.lower()}" for e in self.params.extensions)
            self._items = expand_files(self.params.paths, exts, "video files")
        return self._items

    def num_episodes(self) -> int:
        return len(self.items())

    def episode(self, index: int, seed: int):
        p = self.params
        item = self.items()[index]
        video = decode_video(item.path, p.backend, label=item.name)
        idx, fps = select_indices(video.times, video.fps, p, item.name)
        rgb = np.stack([video.frames[i] for i in idx])
        clip, k_note = self.camera_clip(rgb, item)
        instruction, embodiment = lookup_instruction(p, item)
        extra = {"file": item.name, "decoder": video.backend, "source_fps": video.fps,
                 "source_frames": len(video.frames), "frame_indices": idx.tolist(),
                 "intrinsics": k_note, "poses": "unknown: identity"}
        return make_episode(self.name, index, seed, fps, instruction, embodiment, clip, extra)

    def camera_clip(self, frames: np.ndarray, item: InputItem):
        """(CameraClip, note on K) of the selected frames (sources/rgbdn_video.py overrides it)."""
        return make_camera_clip(self.params.camera, frames, self.params, item.name)
