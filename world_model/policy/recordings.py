"""Rollouts saved for looking at: an mp4 per episode (PyAV, written under a temporary name and
renamed) or a rerun recording per episode (the first camera's frames on a step timeline)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dataengine.api import atomic_write_bytes, encode_h264


def save_video(path: Path, frames: list[np.ndarray], fps: float) -> Path:
    rgb = np.stack(frames)
    H, W = rgb.shape[1:3]
    rgb = rgb[:, : H - H % 2, : W - W % 2]          # H.264 needs even sizes
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, encode_h264(rgb, fps))
    return path


def save_rrd(path: Path, frames: list[np.ndarray], name: str, success: bool) -> Path:
    import rerun as rr

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    rec = rr.RecordingStream("world_model_policy")
    rec.set_sinks(rr.FileSink(str(tmp)))
    rec.log("episode", rr.TextDocument(f"{name}: {'success' if success else 'failure'}"), static=True)
    for i, frame in enumerate(frames):
        rec.set_time("step", sequence=i)
        rec.log("camera/rgb", rr.Image(frame))
    rec.flush()
    rec.disconnect()
    os.replace(tmp, path)
    return path
