"""Folders of image frames as episodes: one folder = one episode of one camera.

Frames are the folder's image files in natural order (frame_2 before frame_10). An optional
depth subfolder (`depth_subfolder`, e.g. `depth/`) holds one 16-bit PNG (or .npy / float TIFF)
per colour frame, scaled to metres by `depth_scale` (0.001: millimetres): sensor depth, stored
as metric and marked so in provenance.
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
from pydantic import Field

from ..codecs import npy_header
from ..errors import InputError
from ..image_header import read_image
from ..limits import MAX_IMAGE_SIDE
from .inputs import IMAGE_EXTENSIONS, InputItem, expand_folders
from .instructions import InstructionOptions, lookup_instruction
from .real_clip import make_camera_clip, make_episode
from .resample import FrameOptions, select_indices


class FrameFolderSource:
    class Params(FrameOptions, InstructionOptions):
        paths: list[str] = Field(min_length=1, description="episode folders, parents of them, or globs")
        source_fps: float = Field(10.0, gt=0, description="the rate the frames were captured at")
        depth_subfolder: str | None = Field(None, description="subfolder with per-frame depth images")
        depth_scale: float = Field(0.001, gt=0, description="metres per stored depth unit")
        camera: str = Field("main", pattern=r"^[A-Za-z0-9_\-]+$")

    def __init__(self, params: "FrameFolderSource.Params", name: str):
        self.params, self.name = params, name
        self._items: list[InputItem] | None = None

    def items(self) -> list[InputItem]:
        if self._items is None:
            exclude = (self.params.depth_subfolder,) if self.params.depth_subfolder else ()
            self._items = expand_folders(self.params.paths, "frame folders", exclude)
        return self._items

    def num_episodes(self) -> int:
        return len(self.items())

    def episode(self, index: int, seed: int):
        p = self.params
        item = self.items()[index]
        files = frame_files(item.path)
        times = np.arange(len(files)) / p.source_fps
        idx, fps = select_indices(times, p.source_fps, p, item.name)
        rgb = np.stack(_read_colour_frames(files, idx, item.name))
        depth = self._read_depth(item, files, idx, rgb.shape[1:3])
        prov = {"name": "sensor", "version": "1", "weights": None,
                "params": {"subfolder": p.depth_subfolder, "scale_m": p.depth_scale}}
        clip, k_note = make_camera_clip(p.camera, rgb, p, item.name, depth=depth,
                                        depth_provenance=prov)
        instruction, embodiment = lookup_instruction(p, item)
        extra = {"folder": item.name, "source_fps": p.source_fps, "source_frames": len(files),
                 "frame_indices": idx.tolist(), "intrinsics": k_note, "poses": "unknown: identity"}
        return make_episode(self.name, index, seed, fps, instruction, embodiment, clip, extra)

    def _read_depth(self, item: InputItem, files: list[Path], idx, size) -> np.ndarray | None:
        if self.params.depth_subfolder is None:
            return None
        folder = item.path / self.params.depth_subfolder
        by_stem = {f.stem: f for f in folder.iterdir() if f.is_file()} if folder.is_dir() else {}
        frames = []
        for i in idx:
            f = by_stem.get(files[i].stem)
            if f is None:
                raise InputError(f"{item.name}: frame {files[i].name} has no depth file in "
                                 f"{self.params.depth_subfolder}/")
            d = _read_depth_file(f, f"{item.name}/{self.params.depth_subfolder}/{f.name}")
            if d.shape != tuple(size):
                raise InputError(f"{item.name}/{self.params.depth_subfolder}/{f.name}: depth is "
                                 f"{d.shape[1]}x{d.shape[0]}, colour is {size[1]}x{size[0]} "
                                 f"(mismatched frame sizes)")
            frames.append(d.astype(np.float32) * self.params.depth_scale)
        return np.stack(frames)


def frame_files(folder: Path) -> list[Path]:
    files = [f for f in folder.iterdir() if f.is_file() and f.suffix.lower() in IMAGE_EXTENSIONS]
    return sorted(files, key=lambda f: [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", f.name)])


def _read_colour_frames(files: list[Path], idx, where: str) -> list[np.ndarray]:
    frames, first = [], None
    for i in idx:
        f = files[i]
        img = read_image(f, cv2.IMREAD_COLOR, f"{where}/{f.name}")
        if img is None:
            raise InputError(f"{where}/{f.name}: not a readable image")
        if first is None:
            first = (f.name, img.shape)
        elif img.shape != first[1]:
            raise InputError(f"{where}/{f.name}: frame is {img.shape[1]}x{img.shape[0]}, "
                             f"{first[0]} is {first[1][1]}x{first[1][0]} (mismatched frame sizes)")
        frames.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
    return frames


def _read_depth_file(f: Path, where: str) -> np.ndarray:
    if f.suffix.lower() == ".npy":
        try:
            with open(f, "rb") as fh:
                shape, _ = npy_header(fh.read(1 << 16))   # the shape, before the array is allocated
            if len(shape) != 2 or max(shape) > MAX_IMAGE_SIDE:
                raise InputError(f"{where}: depth array is {list(shape)}, expected [H, W] with "
                                 f"sides of at most {MAX_IMAGE_SIDE}")
            arr = np.load(f, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise InputError(f"{where}: not a readable .npy depth file ({exc})") from exc
    else:
        arr = read_image(f, cv2.IMREAD_UNCHANGED, where)
        if arr is None:
            raise InputError(f"{where}: not a readable depth image")
    if arr.ndim != 2:
        raise InputError(f"{where}: depth must be single-channel, got shape {arr.shape}")
    return arr
