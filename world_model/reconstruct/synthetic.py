"""Synthetic clips with ground truth for tests and the ablation benchmark.

Scenes come from the data engine's sources: the PyBullet tasks (a Franka Panda and the objects it
moves, exact depth/normals and exact flow from the links' motion, `pybullet_clip`) or the procedural
source (a table and spheres, one moving; its exact flow follows from the sphere's path,
`procedural_clip`). corrupt() makes depth and normals wrong
the way generated videos are: per-frame scale/shift flicker, blur, noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from dataengine.api import backproject, make_source, project, transform_points


@dataclass
class SyntheticClip:
    rgb: np.ndarray; depth: np.ndarray; normal: np.ndarray; K: np.ndarray  # noqa: E702
    T_world_cam: np.ndarray; flow: np.ndarray; segmentation: np.ndarray  # noqa: E702
    moving: np.ndarray      # [T,H,W] bool: pixels of parts that move (scored apart from the rest)
    valid: np.ndarray       # [T,H,W] bool: depth > 0 and the normal is ground truth


def procedural_clip(frames=8, height=64, width=64, seed=0, camera="front") -> SyntheticClip:
    src = make_source("procedural", "synthetic", {"frames": frames, "height": height,
                                                   "width": width, "cameras": [camera]})
    ep = src.episode(0, seed)
    cam = ep.cameras[0]
    flow = _exact_flow(cam.depth, cam.segmentation, cam.K, cam.T_world_cam, ep.ee_pose[:, :3, 3])
    return SyntheticClip(cam.rgb, cam.depth.astype(np.float64), cam.normal.astype(np.float64),
                         cam.K, cam.T_world_cam, flow, cam.segmentation, cam.segmentation == 2,
                         cam.depth > 0)


def pybullet_clip(frames=8, height=64, width=64, seed=0, task="pick_and_place", camera="front",
                  start: float | None = None, subsample=False) -> SyntheticClip:
    """`frames` consecutive frames (10 fps) of one PyBullet expert episode with the source's exact
    flow: from `start` (a fraction of the episode), or by default the window with the most moving
    pixels (experts pause between motions). subsample=True instead keeps `frames` frames spread
    evenly over the whole episode (cheaper to render: timing runs)."""
    params = {"tasks": [task], "cameras": [camera], "height": height, "width": width, "flow": True,
              "max_frames": frames if subsample else 1000}
    cam = make_source("pybullet", "synthetic", params).episode(0, seed).cameras[0]
    n = cam.depth.shape[0]
    if n < frames:
        raise ValueError(f"pybullet task {task!r} seed {seed}: {n} frames, fewer than {frames}")
    speed = np.maximum(np.linalg.norm(cam.flow, axis=-1), np.linalg.norm(cam.flow_backward, axis=-1))
    if subsample:
        s = 0
    elif start is not None:
        s = min(int(start * n), n - frames)
    else:
        busy = np.convolve((speed > 0.5).sum((1, 2)), np.ones(frames), "valid")
        s = int(np.argmax(busy))
    window = slice(s, s + frames)
    flow = cam.flow[window].copy()
    flow[-1] = 0.0                                       # the clip's last frame has no successor
    speed = speed[window]
    return SyntheticClip(cam.rgb[window], cam.depth[window].astype(np.float64),
                         cam.normal[window].astype(np.float64), cam.K, cam.T_world_cam[window],
                         flow, cam.segmentation[window], speed > 0.5,
                         cam.valid[window] & (cam.depth[window] > 0))


def _exact_flow(depth, seg, K, T_wc, path, effector_id=2):
    """Forward flow: static pixels 0, effector pixels move with the sphere's translation."""
    flow = np.zeros(depth.shape + (2,), np.float32)
    for t in range(depth.shape[0] - 1):
        m = seg[t] == effector_id
        if not m.any():
            continue
        T_cw = np.linalg.inv(T_wc[t])
        X = transform_points(T_wc[t], backproject(depth[t], K)[m])
        uv_next = project(transform_points(T_cw, X + (path[t + 1] - path[t])), K)
        v, u = np.nonzero(m)
        flow[t][m] = uv_next - np.stack([u, v], 1)
    return flow


def corrupt(depth, normal, seed=0, flicker=0.05, shift=0.02, noise=0.01, blur_px=1.5,
            normal_noise_deg=3.0):
    """(depth, normal) as a generator might produce them: per-frame scale (1 +- flicker) and shift
    (+- shift metres), Gaussian blur of blur_px, multiplicative noise, blurred noisy normals."""
    rng = np.random.default_rng(seed)
    out_d, out_n = np.zeros_like(depth), np.zeros_like(normal)
    for t in range(depth.shape[0]):
        valid = depth[t] > 0
        d = cv2.GaussianBlur(depth[t], (0, 0), blur_px) if blur_px > 0 else depth[t].copy()
        d = d * (1 + rng.uniform(-flicker, flicker)) + rng.uniform(-shift, shift)
        d *= np.exp(rng.normal(0, noise, d.shape))
        out_d[t] = np.where(valid, np.maximum(d, 1e-3), 0.0)
        n = normal[t] + rng.normal(0, np.radians(normal_noise_deg), normal[t].shape)
        n = cv2.GaussianBlur(n, (0, 0), 0.7)
        n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-9)
        out_n[t] = np.where(valid[..., None], n, 0.0)
    return out_d, out_n
