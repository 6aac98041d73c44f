"""Frame selection, resize and centre-crop for real videos, shared by the video, frame-folder and
MCAP sources. Intrinsics follow every resize and crop (dataengine.frames does the arithmetic)."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from ..errors import InputError
from ..frames import apply_resize_crop
from ..geometry import intrinsics_from_fov
from .base import SourceParams


class FrameOptions(SourceParams):
    """Recipe options for which frames to keep and at what size (a mixin for source Params)."""

    num_frames: int | None = Field(None, ge=1, description="N evenly spaced frames (the paper: 49)")
    fps: float | None = Field(None, gt=0, description="resample to this frame rate instead")
    max_frames: int | None = Field(None, ge=1, description="keep at most this many (after resampling)")
    too_short: Literal["repeat", "keep", "error"] = Field(
        "repeat", description="num_frames larger than the input: repeat frames, keep all, or fail")
    resize: tuple[int, int] | None = Field(None, description="(H, W) exact resize")
    resize_short: int | None = Field(None, ge=8, description="resize the shorter side to this")
    crop: tuple[int, int] | None = Field(None, description="(H, W) centre crop after resizing")
    fov_deg: float = Field(60.0, gt=1, lt=170, description="vertical FOV assumed when K is unknown")
    intrinsics: tuple[float, float, float, float] | None = Field(
        None, description="(fx, fy, cx, cy) in pixels of the original frames; overrides fov_deg")

    @model_validator(mode="after")
    def _one_resampling(self):
        if self.num_frames is not None and self.fps is not None:
            raise ValueError("give num_frames or fps, not both")
        if self.resize is not None and self.resize_short is not None:
            raise ValueError("give resize or resize_short, not both")
        for name in ("resize", "crop"):
            size = getattr(self, name)
            if size is not None and min(size) < 8:
                raise ValueError(f"{name} {size}: sides must be at least 8 pixels")
        return self


def select_indices(times: np.ndarray, source_fps: float, opts: FrameOptions, where: str
                   ) -> tuple[np.ndarray, float]:
    """Indices into the decoded frames (with timestamps `times`, seconds) and the output fps."""
    T = len(times)
    if T == 0:
        raise InputError(f"{where}: no frames")
    idx, fps = np.arange(T), source_fps
    if opts.num_frames is not None:
        if T < opts.num_frames and opts.too_short == "error":
            raise InputError(f"{where}: {T} frames, fewer than num_frames={opts.num_frames}")
        n = opts.num_frames if T >= opts.num_frames or opts.too_short == "repeat" else T
        idx = np.rint(np.linspace(0, T - 1, n)).astype(np.int64)
        span = float(times[-1] - times[0])
        fps = (n - 1) / span if n > 1 and span > 0 else source_fps
    elif opts.fps is not None:
        targets = times[0] + np.arange(0, float(times[-1] - times[0]) + 1e-9, 1.0 / opts.fps)
        idx = nearest_indices(times, targets)
        fps = opts.fps
    if opts.max_frames is not None:
        idx = idx[:opts.max_frames]
    return idx.astype(np.int64), float(fps)


def nearest_indices(times: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """For each target, the index of the nearest time (the earliest on ties), as
    |times[None] - targets[:, None]|.argmin(1) gives, in O((T + N) log T) memory-light steps
    instead of a T x N matrix (10 minutes of video at fps 1000 would be 10^10 entries)."""
    order = np.argsort(times, kind="stable")
    st = np.asarray(times, np.float64)[order]
    j = np.clip(np.searchsorted(st, targets), 1, len(st) - 1) if len(st) > 1 else np.zeros(len(targets), int)
    lo = np.maximum(j - 1, 0)
    a, b = order[np.searchsorted(st, st[lo])], order[np.searchsorted(st, st[j])]   # earliest of equals
    d_lo, d_hi = np.abs(targets - st[lo]), np.abs(st[j] - targets)
    return np.where(d_lo < d_hi, a, np.where(d_hi < d_lo, b, np.minimum(a, b)))


def default_intrinsics(width: int, height: int, opts: FrameOptions) -> tuple[np.ndarray, str]:
    """K at the original resolution and a note saying where it came from (for `extra`)."""
    if opts.intrinsics is not None:
        fx, fy, cx, cy = opts.intrinsics
        return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], np.float64), "recipe intrinsics"
    K = intrinsics_from_fov(width, height, opts.fov_deg)
    return K, f"assumed: vertical fov_deg={opts.fov_deg}, principal point at the image centre"


def resize_and_crop(arrays: dict[str, np.ndarray], K: np.ndarray, opts: FrameOptions, where: str
                    ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Resize then centre-crop every [T,H,W,...] array in `arrays` (rgb area-interpolated, geometry
    nearest neighbour); returns the arrays and K after both."""
    T, H, W = arrays["rgb"].shape[:3]
    resize = opts.resize
    if opts.resize_short is not None:
        s = opts.resize_short / min(H, W)
        resize = (max(1, round(H * s)), max(1, round(W * s)))
    if opts.crop is not None:
        h, w = resize or (H, W)
        if opts.crop[0] > h or opts.crop[1] > w:
            raise InputError(f"{where}: crop {tuple(opts.crop)} is larger than the frames ({h}, {w})")
    if resize is None and opts.crop is None:
        return arrays, K
    out = apply_resize_crop({"meta": {"K": K.tolist(), "num_frames": T}, **arrays}, np.arange(T),
                            resize, opts.crop)
    K2 = out.pop("K")
    out.pop("meta")
    return out, K2
