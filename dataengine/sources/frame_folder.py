"""Folders of image frames as episodes: one folder = one episode of one camera.

Frames are the folder's image files in natural order (frame_2 before frame_10). Geometry may come
with them (bring your own depth and normals, sources/given_geometry.py): a depth subfolder
(`depth_subfolder`, e.g. `depth/`) with one file per colour frame (same stem) of the kind
`depth_kind` (metric: value x `depth_scale` metres, stored as sensor depth; relative or disparity,
optionally made metric by `depth_to_metric`), and a normals subfolder (`normal_subfolder`) with
one normal image per frame in `normal_convention` axes. Both are checked against the colour
frames' count and size, and provenance records the kind and the convention.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from pydantic import Field, model_validator

from ..errors import InputError
from ..image_header import read_image
from . import given_geometry as G
from .added_params import AddedParams
from .inputs import IMAGE_EXTENSIONS, InputItem, expand_folders
from .instructions import InstructionOptions, lookup_instruction
from .real_clip import make_camera_clip, make_episode
from .resample import FrameOptions, select_indices


class FrameFolderSource:
    class Params(FrameOptions, InstructionOptions, AddedParams):
        paths: list[str] = Field(min_length=1, description="episode folders, parents of them, or globs")
        source_fps: float = Field(10.0, gt=0, description="the rate the frames were captured at")
        depth_subfolder: str | None = Field(None, description="subfolder with per-frame depth files")
        depth_scale: float = Field(0.001, gt=0, description="metric depth: metres per stored unit")
        camera: str = Field("main", pattern=r"^[A-Za-z0-9_\-]+$")
        depth_kind: Literal["metric", "relative", "disparity"] = Field(
            "metric", description="what the depth files hold (relative: [0, 1], 0 = near)")
        depth_invert: bool = Field(False, description="relative depth stored as 1 - relative (near bright)")
        depth_to_metric: tuple[float, float] | None = Field(
            None, description="[scale, shift] of relative/disparity depth when known: stored as metric")
        normal_subfolder: str | None = Field(None, description="subfolder with per-frame normal images")
        normal_convention: Literal["opencv", "opengl"] = Field(
            "opencv", description="axes of the normal files: opencv (y down, z forward) or opengl (y up, z back)")
        added_params = ("depth_kind", "depth_invert", "depth_to_metric", "normal_subfolder",
                        "normal_convention")

        @model_validator(mode="after")
        def _geometry_options(self):
            if self.depth_subfolder is None and (self.depth_kind != "metric" or self.depth_invert
                                                 or self.depth_to_metric is not None):
                raise ValueError("depth_kind, depth_invert and depth_to_metric need depth_subfolder")
            if self.depth_invert and self.depth_kind != "relative":
                raise ValueError("depth_invert applies to depth_kind relative (1 - relative, near bright)")
            if self.depth_to_metric is not None and self.depth_kind == "metric":
                raise ValueError("depth_to_metric maps relative or disparity depth; metric depth uses depth_scale")
            if self.depth_subfolder is not None and self.depth_subfolder == self.normal_subfolder:
                raise ValueError("depth_subfolder and normal_subfolder must differ")
            return self

    def __init__(self, params: "FrameFolderSource.Params", name: str):
        self.params, self.name = params, name
        self._items: list[InputItem] | None = None

    def items(self) -> list[InputItem]:
        if self._items is None:
            exclude = tuple(s for s in (self.params.depth_subfolder, self.params.normal_subfolder) if s)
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
        normal = self._read_normals(item, files, idx, rgb.shape[1:3])
        kind = "metric" if p.depth_to_metric is not None else p.depth_kind
        clip, k_note = make_camera_clip(p.camera, rgb, p, item.name, depth=depth, depth_kind=kind,
                                        depth_provenance=self._depth_provenance(), normal=normal,
                                        normal_provenance=self._normal_provenance())
        instruction, embodiment = lookup_instruction(p, item)
        extra = {"folder": item.name, "source_fps": p.source_fps, "source_frames": len(files),
                 "frame_indices": idx.tolist(), "intrinsics": k_note, "poses": "unknown: identity"}
        return make_episode(self.name, index, seed, fps, instruction, embodiment, clip, extra)

    def _depth_provenance(self) -> dict:
        p = self.params
        if p.depth_kind == "metric":   # as before the other kinds existed: sensor depth
            return {"name": "sensor", "version": "1", "weights": None,
                    "params": {"subfolder": p.depth_subfolder, "scale_m": p.depth_scale}}
        return {"name": "given", "version": "1", "weights": None,
                "params": {"subfolder": p.depth_subfolder,
                           **G.depth_note(p.depth_kind, p.depth_invert, p.depth_to_metric)}}

    def _normal_provenance(self) -> dict:
        return {"name": "given", "version": "1", "weights": None,
                "params": {"subfolder": self.params.normal_subfolder,
                           "convention": self.params.normal_convention, "converted_to": "opencv"}}

    def _read_depth(self, item: InputItem, files: list[Path], idx, size) -> np.ndarray | None:
        p = self.params
        if p.depth_subfolder is None:
            return None
        frames = []
        for f, where in _geometry_files(item, p.depth_subfolder, files, idx, "depth"):
            d = G.read_array(f, where, 1)
            _check_size(d, size, where, "depth")
            frames.append(G.depth_values(d, p.depth_kind, p.depth_scale, p.depth_invert,
                                         p.depth_to_metric, where))
        return np.stack(frames)

    def _read_normals(self, item: InputItem, files: list[Path], idx, size) -> np.ndarray | None:
        p = self.params
        if p.normal_subfolder is None:
            return None
        frames = []
        for f, where in _geometry_files(item, p.normal_subfolder, files, idx, "normal"):
            n = G.read_array(f, where, 3)
            _check_size(n, size, where, "normals")
            frames.append(G.normal_vectors(n, p.normal_convention, where))
        return np.stack(frames)


def _geometry_files(item: InputItem, subfolder: str, files: list[Path], idx, what: str):
    """(file, name for errors) of the subfolder's file for each selected colour frame."""
    by_stem = G.match_files(item.path / subfolder, files, item.name, what)
    for i in idx:
        f = by_stem[files[i].stem]
        yield f, f"{item.name}/{subfolder}/{f.name} (frame {i}, {files[i].name})"


def _check_size(arr: np.ndarray, size, where: str, what: str) -> None:
    if arr.shape[:2] != tuple(size):
        raise InputError(f"{where}: {what} is {arr.shape[1]}x{arr.shape[0]}, colour is "
                         f"{size[1]}x{size[0]} (mismatched frame sizes)")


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
    """A depth file's values as stored ([H, W]); kept for callers of the earlier name."""
    return G.read_array(f, where, 1)
