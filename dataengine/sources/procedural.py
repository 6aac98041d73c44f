"""A small built-in procedural source: ray-cast spheres on a checkered table, exact geometry.

Depth, normals and segmentation are computed analytically from the same ray casts that shade the
RGB, so they are exact (up to float precision). One sphere ("effector") moves along a smooth random
path and "grasps" (gripper closes) at a keyframe; its path is the episode's state and 7-DoF action.
It needs nothing but numpy, which makes it the source of the fast tests.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from .. import geometry
from ..episode import CameraClip, Episode
from .base import SourceParams

CAMERA_POSES = {  # name -> eye position (metres); every camera looks at the table centre
    "front": (1.2, 0.0, 0.8), "left": (0.5, 1.0, 0.7), "right": (0.5, -1.0, 0.7),
    "overhead": (0.05, 0.0, 1.5),
}
TABLE_HALF_SIZE = 0.8  # metres; beyond the table rays hit nothing (depth 0, invalid)
INSTRUCTIONS = ("move the red ball to the target", "push the ball across the table",
                "bring the ball over to the other side")


class ProceduralSource:
    class Params(SourceParams):
        frames: int = Field(16, ge=2, le=1000)
        height: int = Field(64, ge=8, le=2048)
        width: int = Field(64, ge=8, le=2048)
        fov_deg: float = Field(60.0, gt=1, lt=170)
        fps: float = Field(10.0, gt=0)
        cameras: list[Literal["front", "left", "right", "overhead"]] = ["front", "left"]
        num_objects: int = Field(3, ge=0, le=16)
        embodiment: str = "procedural_sphere"

    def __init__(self, params: "ProceduralSource.Params", name: str):
        self.params, self.name = params, name

    def episode(self, index: int, seed: int) -> Episode:
        p = self.params
        rng = np.random.default_rng(seed)
        spheres = _random_spheres(rng, p.num_objects)
        path = _effector_path(rng, p.frames)
        grasp_at = int(rng.integers(p.frames // 4, max(p.frames // 4 + 1, 3 * p.frames // 4)))
        K = geometry.intrinsics_from_fov(p.width, p.height, p.fov_deg)
        cams = []
        for cam_name in p.cameras:
            eye = np.asarray(CAMERA_POSES[cam_name]) + rng.normal(0, 0.01, 3)
            T = geometry.look_at(eye, (0.0, 0.0, 0.05))
            cams.append(_render_camera(cam_name, K, T, spheres, path, p.height, p.width))
        gripper = (np.arange(p.frames) >= grasp_at).astype(np.float32)
        state = np.concatenate([path, gripper[:, None]], axis=1).astype(np.float32)
        next_pos = np.concatenate([path[1:], path[-1:]], axis=0)
        action = np.concatenate([next_pos, np.zeros((p.frames, 3)), gripper[:, None]], 1)
        ee = np.tile(np.eye(4), (p.frames, 1, 1))
        ee[:, :3, 3] = path
        return Episode(
            episode_id=f"{self.name}-{index:06d}", source=self.name, seed=seed, fps=p.fps,
            instruction=INSTRUCTIONS[int(rng.integers(len(INSTRUCTIONS)))], embodiment=p.embodiment,
            cameras=cams, state=state, state_names=["x", "y", "z", "gripper"],
            action=action.astype(np.float32), ee_pose=ee,
            keyframes=sorted({0, grasp_at, p.frames - 1}),
            extra={"num_objects": p.num_objects},
        )


def _random_spheres(rng, n):
    """[(centre, radius, colour)] resting on the table, the effector (red) first."""
    out = [(None, 0.06, np.array([220, 40, 40], np.float64))]
    for _ in range(n):
        r = float(rng.uniform(0.04, 0.1))
        c = np.array([rng.uniform(-0.35, 0.35), rng.uniform(-0.35, 0.35), r])
        out.append((c, r, rng.uniform(60, 230, 3)))
    return out


def _effector_path(rng, frames):
    """A smooth path [T,3] above the table from one random point to another, with a bump in z."""
    a, b = rng.uniform(-0.3, 0.3, 2), rng.uniform(-0.3, 0.3, 2)
    s = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, frames))
    xy = a[None] + (b - a)[None] * s[:, None]
    z = 0.06 + 0.1 * np.sin(np.pi * s)
    return np.concatenate([xy, z[:, None]], axis=1)


def _render_camera(name, K, T, spheres, path, H, W) -> CameraClip:
    frames = [_render_frame(K, T, spheres, pos, H, W) for pos in path]
    rgb, depth, normal, seg = (np.stack(x) for x in zip(*frames))
    labels = {0: "background", 1: "table", 2: "effector"}
    labels.update({i + 2: f"ball_{i}" for i in range(1, len(spheres))})
    return CameraClip(name=name, rgb=rgb, K=K, T_world_cam=np.tile(T, (len(path), 1, 1)),
                      depth=depth, depth_kind="metric", normal=normal, segmentation=seg,
                      segmentation_labels=labels, valid=depth > 0,
                      provenance={"depth": {"name": "procedural_raycast"},
                                  "normal": {"name": "procedural_analytic"}})


def _render_frame(K, T, spheres, effector_pos, H, W):
    u, v = geometry.pixel_grid(H, W)
    d_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    R, eye = T[:3, :3], T[:3, 3]
    d = d_cam @ R.T  # world ray per pixel; ray parameter t equals z-depth because d_cam.z = 1
    t_best = np.full((H, W), np.inf)
    n_world = np.zeros((H, W, 3))
    seg = np.zeros((H, W), np.int32)
    colour = np.zeros((H, W, 3))
    with np.errstate(divide="ignore", invalid="ignore"):
        t_plane = np.where(d[..., 2] < 0, -eye[2] / d[..., 2], np.inf)
    px = eye + np.where(np.isfinite(t_plane), t_plane, 0)[..., None] * d
    t_plane = np.where(np.all(np.abs(px[..., :2]) <= TABLE_HALF_SIZE, -1), t_plane, np.inf)
    hit = t_plane < t_best
    t_best[hit], seg[hit], n_world[hit] = t_plane[hit], 1, (0, 0, 1)
    checker = ((np.floor(px[..., 0] / 0.1) + np.floor(px[..., 1] / 0.1)) % 2)[hit]
    colour[hit] = np.where(checker[:, None] > 0, [200, 190, 170], [120, 110, 100])
    for i, (c, r, col) in enumerate(spheres):
        c = effector_pos if c is None else c
        oc = eye - c
        a = np.sum(d * d, -1)
        b = 2 * np.sum(d * oc, -1)
        disc = b * b - 4 * a * (oc @ oc - r * r)
        with np.errstate(invalid="ignore"):
            t = np.where(disc >= 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
        hit = (t > 0) & (t < t_best)
        t_best[hit], seg[hit] = t[hit], i + 2
        n_world[hit] = (eye + t[hit][:, None] * d[hit] - c) / r
        colour[hit] = col
    valid = np.isfinite(t_best)
    light = np.array([0.4, 0.3, 0.85]) / np.linalg.norm([0.4, 0.3, 0.85])
    shade = 0.35 + 0.65 * np.clip(n_world @ light, 0, 1)
    rgb = np.where(valid[..., None], colour * shade[..., None], [70, 90, 120])
    depth = np.where(valid, t_best, 0.0).astype(np.float32)
    normal = (n_world @ R).astype(np.float32)  # camera frame: R^T n, written row-wise
    return np.clip(rgb, 0, 255).astype(np.uint8), depth, normal, seg
