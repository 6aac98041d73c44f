"""Geometric surface normals: analytic per primitive shape, ray casts for meshes.

For each pixel the segmentation names the body and link, the linearised depth gives the 3D point,
and the link's collision shapes (boxes, cylinders, spheres: what our scenes are built from) give
the exact normal at that point: the face of the nearest shape surface. Links made of meshes (the
Panda) are ray cast instead. A pixel is valid when its point lies on the chosen surface (within
AGREE_M), which rejects silhouette pixels whose depth mixes two surfaces.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from ... import geometry
from . import cameras as cams

AGREE_M = cams.AGREE_M


def _link_frame(cid, uid, link):
    """World pose of the frame collision shapes are given in (the link's inertial frame)."""
    if link < 0:
        pos, orn = p.getBasePositionAndOrientation(uid, physicsClientId=cid)
    else:
        pos, orn = p.getLinkState(uid, link, computeForwardKinematics=True, physicsClientId=cid)[:2]
    return np.asarray(pos), Rotation.from_quat(orn)


def _shape_normals(kind, dims, q):
    """(distance to the surface [N], normal [N,3]) of points q [N,3] in a shape's local frame."""
    if kind == p.GEOM_BOX:
        d = np.abs(q) - np.asarray(dims[:3]) / 2
        axis = np.argmax(d, axis=1)
        n = np.zeros_like(q)
        n[np.arange(len(q)), axis] = np.sign(q[np.arange(len(q)), axis])
        return d.max(axis=1), n
    if kind == p.GEOM_CYLINDER:
        height, radius = dims[0], dims[1]
        r = np.linalg.norm(q[:, :2], axis=1)
        d_side, d_cap = r - radius, np.abs(q[:, 2]) - height / 2
        side = d_side > d_cap
        n = np.zeros_like(q)
        n[side, :2] = q[side, :2] / np.maximum(r[side, None], 1e-12)
        n[~side, 2] = np.sign(q[~side, 2])
        return np.maximum(d_side, d_cap), n
    if kind == p.GEOM_SPHERE:
        r = np.linalg.norm(q, axis=1)
        return r - dims[0], q / np.maximum(r[:, None], 1e-12)
    if kind == p.GEOM_PLANE:
        return q[:, 2], np.tile([0.0, 0.0, 1.0], (len(q), 1))
    return None


def link_normals(cid, uid, link, pts_world):
    """(|distance| [N], world normals [N,3]) on the nearest primitive of a link; None if a mesh."""
    shapes = p.getCollisionShapeData(uid, link, physicsClientId=cid)
    if not shapes:
        return None
    pos, rot = _link_frame(cid, uid, link)
    best_d = np.full(len(pts_world), np.inf)
    best_n = np.zeros_like(pts_world)
    for s in shapes:
        local_rot = Rotation.from_quat(s[6])
        R = rot * local_rot
        origin = pos + rot.apply(s[5])
        q = R.inv().apply(pts_world - origin)
        out = _shape_normals(s[2], s[3], q)
        if out is None:
            return None
        d, n = np.abs(out[0]), R.apply(out[1])
        closer = d < best_d
        best_d[closer], best_n[closer] = d[closer], n[closer]
    return best_d, best_n


def compute(cid, K, T_world_cam, depth, raw_seg, threads=1):
    """Camera-frame unit normals (facing the camera) and the valid mask, from scene geometry."""
    H, W = depth.shape
    pts_cam = geometry.backproject(depth, K)
    pts_world = geometry.transform_points(T_world_cam, pts_cam)
    n_world = np.zeros((H, W, 3))
    valid = np.zeros((H, W), bool)
    rays = np.zeros((H, W), bool)
    for value in np.unique(raw_seg[depth > 0]):
        if value < 0:
            continue
        uid, link = int(value) & ((1 << 24) - 1), (int(value) >> 24) - 1
        m = (raw_seg == value) & (depth > 0)
        out = link_normals(cid, uid, link, pts_world[m])
        if out is None:
            rays |= m
            continue
        n_world[m] = out[1]
        valid[m] = out[0] < AGREE_M
    if rays.any():
        _ray_normals(cid, K, T_world_cam, depth, raw_seg, rays, n_world, valid, threads)
    n_cam = n_world @ T_world_cam[:3, :3]
    n_cam[np.sum(n_cam * pts_cam, axis=-1) > 0] *= -1
    fallback = geometry.depth_to_normals(depth, K)
    return np.where(valid[..., None], n_cam, fallback).astype(np.float32), valid


def _ray_normals(cid, K, T, depth, raw_seg, mask, n_world, valid, threads):
    """Ray cast the masked pixels (mesh links), in place."""
    starts, ends = cams.pixel_rays(K, T, *depth.shape)
    idx = np.flatnonzero(mask.ravel())
    frac, normals, uids = cams.cast(cid, starts[idx], ends[idx], threads)
    z = frac * cams.FAR
    seg_uid = raw_seg.ravel()[idx] & ((1 << 24) - 1)
    ok = (uids >= 0) & (np.abs(z - depth.ravel()[idx]) < cams.MESH_AGREE_M) & (uids == seg_uid)
    n_flat, v_flat = n_world.reshape(-1, 3), valid.reshape(-1)
    n_flat[idx] = normals
    v_flat[idx] = ok
