"""Cameras: poses (OpenCV axes), TinyRenderer images, linearised depth, reference ray casts.

Conventions (docs/format.md): T_world_cam maps camera points to the world; K uses integer pixel
centres. TinyRenderer's principal point is (W/2, H/2 - 1), not the image centre (checked by ray casts,
see tests). Depth is the z-buffer linearised to metric z-depth. Normals: normals.py (analytic per
primitive, z-buffer differences on mesh links); ray casts here are the slow reference the geometry
tests compare against ("raycast" mode).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from ... import geometry

NEAR, FAR = 0.01, 6.0
MAX_RAYS = 16383            # rayTestBatch's limit per call
AGREE_M = 0.004             # point-on-surface tolerance for a trusted pixel (primitives: exact)
# Mesh links (the Panda) are convex hulls with a collision margin of about 4 mm in Bullet: their ray
# hits sit that far outside the drawn surface, so a looser tolerance applies to them.
MESH_AGREE_M = 0.008
# Fixed cameras: (eye, target); the robot base is at x = -0.55 facing +x, the workspace near x = 0.05.
FIXED_POSES = {
    "front": ((0.8, 0.0, 0.5), (-0.1, 0.0, 0.05)),
    "overhead": ((0.02, 0.0, 1.15), (0.07, 0.0, 0.0)),
    "left_shoulder": ((-0.4, 0.5, 0.6), (0.15, -0.05, 0.0)),
    "right_shoulder": ((-0.4, -0.5, 0.6), (0.15, 0.05, 0.0)),
}
CAMERA_NAMES = ("front", "overhead", "left_shoulder", "right_shoulder", "wrist")
# Wrist camera in the hand frame (z = approach direction): behind and beside the fingers, looking
# along the approach axis, tilted a little towards the finger tips so they stay in view.
WRIST_IN_HAND = (np.array([0.05, 0.0, 0.02]), Rotation.from_euler("y", -8, degrees=True))


@dataclass
class CameraSpec:
    name: str
    K: np.ndarray
    proj: list             # PyBullet projection matrix (column-major 16)
    T_static: np.ndarray | None   # world <- cam for fixed cameras, None for the wrist camera


def intrinsics(width: int, height: int, fov_deg: float) -> tuple[np.ndarray, list]:
    proj = p.computeProjectionMatrixFOV(fov_deg, width / height, NEAR, FAR)
    P = np.reshape(proj, (4, 4), order="F")
    K = np.array([[P[0, 0] * width / 2, 0, width / 2], [0, P[1, 1] * height / 2, height / 2 - 1],
                  [0, 0, 1]], dtype=np.float64)
    return K, list(proj)


def jitter(T: np.ndarray, rng: np.random.Generator, metres: float, degrees: float,
           on: bool) -> np.ndarray:
    """Perturb a camera pose (always draws, applies only when on: stable draw order)."""
    dt = rng.normal(0, metres, 3)
    dr = Rotation.from_rotvec(np.deg2rad(rng.normal(0, degrees, 3)))
    if not on:
        return T
    out = T.copy()
    out[:3, :3] = T[:3, :3] @ dr.as_matrix()
    out[:3, 3] += dt
    return out


def wrist_pose(hand_pos, hand_orn) -> np.ndarray:
    T = np.eye(4)
    r = Rotation.from_quat(hand_orn)
    off, rot = WRIST_IN_HAND
    T[:3, :3] = (r * rot).as_matrix()
    T[:3, 3] = np.asarray(hand_pos) + r.apply(off)
    return T


def view_matrix(T_world_cam: np.ndarray) -> list:
    """OpenGL view matrix (column-major) from an OpenCV camera pose: flip y and z."""
    view = np.diag([1.0, -1.0, -1.0, 1.0]) @ np.linalg.inv(T_world_cam)
    return view.flatten(order="F").tolist()


def capture(cid, T_world_cam, proj, width, height, light, shadows=False):
    """One TinyRenderer call: raw (rgba [H,W,4] uint8, z-buffer [H,W], segmentation [H,W]) arrays.

    This is the whole cost of "bare" rendering; one call gives colour, depth and the mask."""
    direction, colour = light
    _, _, rgba, zbuf, seg = p.getCameraImage(
        width, height, view_matrix(T_world_cam), proj, lightDirection=list(direction),
        lightColor=list(colour), shadow=int(shadows), lightAmbientCoeff=0.45,
        lightDiffuseCoeff=0.55, lightSpecularCoeff=0.05, renderer=p.ER_TINY_RENDERER,
        flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX, physicsClientId=cid)
    return rgba, zbuf, seg


def linearise(zbuf, height, width, out=None) -> np.ndarray:
    """z-buffer -> metric z-depth float32 [H,W] (0 where nothing was hit: the far plane).

    Computed in float32 (the z-buffer is float32 already; the arithmetic adds at most about one
    z-buffer step of error, under 0.1 mm at 3 m)."""
    z = np.asarray(zbuf, np.float32).reshape(height, width)
    out = np.empty((height, width), np.float32) if out is None else out
    np.multiply(z, np.float32(-(FAR - NEAR)), out=out)
    out += np.float32(FAR)
    np.divide(np.float32(FAR * NEAR), out, out=out)
    out[z >= 1.0] = 0.0
    return out


def convert(rgba, zbuf, seg, height, width):
    """(rgb uint8 [H,W,3], depth float32 metres [H,W], raw segmentation int32 [H,W])."""
    rgb = np.asarray(rgba, np.uint8).reshape(height, width, 4)[..., :3].copy()
    return rgb, linearise(zbuf, height, width), np.asarray(seg, np.int32).reshape(height, width)


def render(cid, T_world_cam, K, proj, width, height, light, shadows=False):
    """(rgb uint8 [H,W,3], depth float32 metres [H,W], raw segmentation [H,W]) from TinyRenderer."""
    return convert(*capture(cid, T_world_cam, proj, width, height, light, shadows), height, width)


def pixel_rays(K, T_world_cam, height, width):
    """Ray start/end points [H*W,3] through pixel centres; the ray parameter times FAR is z-depth."""
    u, v = geometry.pixel_grid(height, width)
    d_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    d_world = d_cam.reshape(-1, 3) @ T_world_cam[:3, :3].T
    eye = T_world_cam[:3, 3]
    return np.broadcast_to(eye, d_world.shape), eye + FAR * d_world


def cast(cid, starts, ends, threads=1):
    """(hit fraction [N], world normal [N,3], body uid [N], -1 = miss) of rays, in batches."""
    n = len(starts)
    frac, normals, uids = np.zeros(n), np.zeros((n, 3)), np.full(n, -1)
    for i in range(0, n, MAX_RAYS):
        hits = p.rayTestBatch(np.asarray(starts[i:i + MAX_RAYS]).tolist(),
                              np.asarray(ends[i:i + MAX_RAYS]).tolist(),
                              numThreads=threads, physicsClientId=cid)
        uids[i:i + len(hits)] = [h[0] for h in hits]
        frac[i:i + len(hits)] = [h[2] for h in hits]
        normals[i:i + len(hits)] = [h[4] for h in hits]
    return frac, normals, uids


def raycast(cid, K, T_world_cam, height, width, threads=1):
    """(z-depth [H,W] (0 = miss), world normals [H,W,3], hit body uid [H,W]) from ray casts."""
    starts, ends = pixel_rays(K, T_world_cam, height, width)
    frac, normals, uids = cast(cid, starts, ends, threads)
    z = np.where(uids >= 0, frac * FAR, 0.0)
    return z.reshape(height, width), normals.reshape(height, width, 3), uids.reshape(height, width)
