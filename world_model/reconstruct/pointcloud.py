"""4D point clouds: per-frame coloured world points from refined depth, PLY files, rerun logging."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dataengine.api import atomic_write_bytes, backproject, transform_points


def frame_points(depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray, rgb: np.ndarray,
                 mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(points [N,3] float32 world, colours [N,3] uint8) of the pixels with depth > 0 (and mask)."""
    if rgb.shape != depth.shape + (3,):
        raise ValueError(f"rgb must be [H,W,3] matching depth {depth.shape}, got {rgb.shape}")
    ok = depth > 0 if mask is None else (depth > 0) & mask
    P = transform_points(T_world_cam, backproject(depth, K)[ok])
    return P.astype(np.float32), rgb[ok].astype(np.uint8)


def write_ply(path: str | Path, points: np.ndarray, colors: np.ndarray | None = None) -> Path:
    """Binary little-endian PLY with float x, y, z and (if given) uchar red, green, blue."""
    points = np.asarray(points, np.float32)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must be [N,3], got {points.shape}")
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if colors is not None:
        colors = np.asarray(colors)
        if colors.shape != points.shape:
            raise ValueError(f"colors must be [N,3] like points, got {colors.shape}")
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    rec = np.empty(len(points), dtype=fields)
    rec["x"], rec["y"], rec["z"] = points.T
    if colors is not None:
        rec["red"], rec["green"], rec["blue"] = colors.astype(np.uint8).T
    props = "".join(f"property {'float' if t == '<f4' else 'uchar'} {n}\n" for n, t in fields)
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(points)}\n{props}"
              "end_header\n")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, header.encode("ascii") + rec.tobytes())   # never half a file
    return path


def read_ply(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Read back what write_ply wrote: (points [N,3], colours [N,3] or None)."""
    data = Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    n = int(next(h for h in header if h.startswith("element vertex")).split()[-1])
    has_color = any(h.endswith(" red") for h in header)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")] if has_color else []
    rec = np.frombuffer(data[end:], dtype=fields, count=n)
    pts = np.stack([rec["x"], rec["y"], rec["z"]], 1)
    cols = np.stack([rec["red"], rec["green"], rec["blue"]], 1) if has_color else None
    return pts, cols


def write_clip_ply(folder: str | Path, points: list, colors: list) -> list[Path]:
    """One PLY per frame, frame_000000.ply, ... (the 4D point cloud)."""
    return [write_ply(Path(folder) / f"frame_{t:06d}.ply", p, c)
            for t, (p, c) in enumerate(zip(points, colors))]


def log_rerun(points: list, colors: list, entity: str = "world/points", fps: float = 10.0,
              rec=None) -> None:
    """Log the 4D point cloud (one Points3D per frame on a "frame" timeline) to a rerun recording:
    rec (an rr.RecordingStream) or, when None, the active global recording (set up by the caller)."""
    import rerun as rr  # optional at import time: only needed when logging

    log = rr if rec is None else rec
    for t, (p, c) in enumerate(zip(points, colors)):
        log.set_time("frame", sequence=t)
        log.set_time("time", duration=t / fps)
        log.log(entity, rr.Points3D(p, colors=c))
