"""Surface normals from scene geometry: analytic for primitive shapes, z-buffer differences for meshes.

For each pixel the segmentation mask names the body and link, the linearised depth gives the 3D point
(camera frame), and the link's collision shapes (boxes, cylinders, spheres, planes: what our scenes
and generated URDFs are built from, and they equal the visual shapes) give the exact normal at that
point: that of the nearest shape surface. A primitive pixel is valid when its point lies on that
surface (within AGREE_M), which rejects the rare pixels whose depth and mask disagree.

Links made of meshes (the Panda: its collision shapes are convex hulls that differ from the drawn
visual meshes, so ray casts against them are not exact either) get normals from the z-buffer: the
cross product of finite differences of back-projected points, taken only between neighbouring pixels
of the same link whose depths are continuous (a depth step over 4 pixel footprints is an occlusion
edge, not a surface). A mesh pixel is valid when it has such a neighbour along both image axes;
other mesh pixels get the direction back towards the camera and are invalid. `mesh="raycast"` ray
casts mesh pixels against the collision hulls instead (the slow reference: about 10 us per ray).

Everything is vectorised per link (pixels are grouped with one radix sort of small integer keys);
shape data is read from PyBullet once per world (ShapeCache), link poses once per link and view.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from ... import geometry
from . import cameras as cams

AGREE_M = cams.AGREE_M
JUMP_PIXELS = 4.0        # a depth step above this many pixel footprints separates two surfaces
PRIMITIVES = (p.GEOM_BOX, p.GEOM_CYLINDER, p.GEOM_SPHERE, p.GEOM_PLANE)


class ShapeCache:
    """Collision shapes per (body, link) of one world, in the link's inertial frame; None = mesh."""

    def __init__(self, cid: int):
        self.cid = cid
        self._shapes: dict[tuple[int, int], list | None] = {}
        self._unmoved = np.zeros(1, bool)
        self._has_mesh: dict[int, bool] = {}

    def set_unmoved(self, uids) -> None:
        """Bodies that have not moved since the previous frame (their normals may be reused)."""
        uids = [u for u in uids if not self.has_mesh(u)]
        self._unmoved = np.zeros(max(uids, default=-1) + 2, bool)
        self._unmoved[uids] = True

    def unmoved(self, raw: np.ndarray) -> np.ndarray:
        """Whether each raw segmentation value names an unmoved body (see set_unmoved)."""
        # raw = -1 (nothing) and unknown uids clip to the table's last entry, which is always False
        return self._unmoved.take(raw & 0xFFFFFF, mode="clip")

    def has_mesh(self, uid: int) -> bool:
        if uid not in self._has_mesh:
            n = p.getNumJoints(uid, physicsClientId=self.cid)
            self._has_mesh[uid] = any(self.get(uid, link) is None for link in range(-1, n))
        return self._has_mesh[uid]

    def get(self, uid: int, link: int):
        key = (uid, link)
        if key not in self._shapes:
            data = p.getCollisionShapeData(uid, link, physicsClientId=self.cid)
            shapes = []
            for s in data:
                if s[2] not in PRIMITIVES:
                    shapes = None
                    break
                shapes.append((s[2], tuple(s[3]), Rotation.from_quat(s[6]).as_matrix(),
                               np.asarray(s[5], float)))
            self._shapes[key] = shapes or None
        return self._shapes[key]


def link_pose(cid, uid, link) -> tuple[np.ndarray, np.ndarray]:
    """(R [3,3], t [3]) world <- the frame collision shapes are given in (the inertial frame)."""
    if link < 0:
        pos, orn = p.getBasePositionAndOrientation(uid, physicsClientId=cid)
    else:
        pos, orn = p.getLinkState(uid, link, computeForwardKinematics=True, physicsClientId=cid)[:2]
    return np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3), np.asarray(pos)


def shape_normals(kind, dims, q):
    """(distance to the surface [N], normal [N,3]) of points q [N,3] in a shape's local frame."""
    if kind == p.GEOM_BOX:
        d = np.abs(q) - np.asarray(dims[:3]) / 2
        axis = np.argmax(d, axis=1)
        rows = np.arange(len(q))
        n = np.zeros_like(q)
        n[rows, axis] = np.where(q[rows, axis] >= 0, 1.0, -1.0)
        return d[rows, axis], n
    if kind == p.GEOM_CYLINDER:
        height, radius = dims[0], dims[1]
        r = np.hypot(q[:, 0], q[:, 1])
        d_side, d_cap = r - radius, np.abs(q[:, 2]) - height / 2
        side = d_side > d_cap
        n = np.zeros_like(q)
        n[side, :2] = q[side, :2] / np.maximum(r[side, None], 1e-12)
        n[~side, 2] = np.where(q[~side, 2] >= 0, 1.0, -1.0)
        return np.maximum(d_side, d_cap), n
    if kind == p.GEOM_SPHERE:
        r = np.linalg.norm(q, axis=1)
        return r - dims[0], q / np.maximum(r[:, None], 1e-12)
    if kind == p.GEOM_PLANE:
        return q[:, 2], np.broadcast_to([0.0, 0.0, 1.0], q.shape).copy()
    raise ValueError(f"not a primitive shape: {kind}")


def _box_faces(R, t, half):
    """The six face normals [6,3] of a box (camera frame, +x +y +z -x -y -z), each turned to face
    the camera for points on that face (the sign of the face plane's offset decides)."""
    faces = np.concatenate([R.T, -R.T])
    offset = faces @ t + np.tile(half, 2)          # n . X for X on the face, X = t + R q
    return np.where((offset > 0)[:, None], -faces, faces)


def primitive_normals(shapes, R_cl, t_cl, P):
    """(|distance| [N], camera-frame normals [N,3] facing the camera) on the nearest shape of a link.

    R_cl, t_cl: camera <- link (inertial) frame; P: camera-frame points [3,N] (rows x, y, z)."""
    f32 = np.float32
    best_d = best = None
    tables, boxes_only = [], all(kind == p.GEOM_BOX for kind, *_ in shapes)
    for k, (kind, dims, R_ls, t_ls) in enumerate(shapes):
        R = R_cl @ R_ls
        t = R_cl @ t_ls + t_cl
        q = R.T.astype(f32) @ P - (R.T @ t).astype(f32)[:, None]        # [3,N] shape frame
        if boxes_only:
            half = np.asarray(dims[:3], float) / 2
            a = np.abs(q) - half.astype(f32)[:, None]
            ax = np.where(a[0] >= a[1], np.where(a[0] >= a[2], 0, 2), np.where(a[1] >= a[2], 1, 2))
            d = np.abs(np.maximum(np.maximum(a[0], a[1]), a[2]))
            q_ax = np.choose(ax, q)
            idx = (ax + 3 * (q_ax < 0) + 6 * k).astype(np.int32)
            tables.append(_box_faces(R, t, half))
        else:
            d, n = shape_normals(kind, dims, q.T)
            d, idx = np.abs(d), n @ R.T.astype(f32)
        if best_d is None:
            best_d, best = d, idx
        else:
            closer = d < best_d
            best_d = np.where(closer, d, best_d)
            best = np.where(closer if boxes_only else closer[:, None], idx, best)
    if boxes_only:
        return best_d, np.take(np.concatenate(tables).astype(f32), best, axis=0)
    n = best.astype(f32)
    n[np.einsum("ij,ji->i", n, P) > 0] *= -1
    return best_d, n


def compute(cid, K, T_world_cam, depth, raw_seg, cache: ShapeCache | None = None, threads=1,
            mesh="depth", previous=None, out=None, link_poses=None):
    """Camera-frame unit normals [H,W,3] float32 (facing the camera, 0 where depth is 0) and the
    valid mask [H,W] from scene geometry. mesh: "depth" (z-buffer differences) or "raycast".

    previous: for a camera that has not moved, (depth, raw_seg, normal, valid) of its last frame:
    pixels that show the same unmoved primitive body (cache.set_unmoved) at the same depth keep their
    normal and valid flag (the same ray meets the same unmoved surface at the same point: the result
    is what computing it again would give), and only the rest is computed.
    out: optional (normal, valid) arrays to fill (e.g. a frame of the clip's arrays).
    link_poses: {(uid, link): (R, t)} world poses recorded when the frame was rendered, for
    computing after the simulator has moved on; links not in it are read from the simulator.
    """
    cache = cache or ShapeCache(cid)
    H, W = depth.shape
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    z_all = depth.reshape(-1)
    raw_all = raw_seg.reshape(-1)
    normal_img, valid_img = out if out is not None else \
        (np.empty((H, W, 3), np.float32), np.empty((H, W), bool))
    normal, valid = normal_img.reshape(-1, 3), valid_img.reshape(-1)
    hit = (z_all > 0) & (raw_all >= 0)
    if previous is not None:
        d0, r0, n0, v0 = previous
        normal_img[...], valid_img[...] = n0, v0
        same = (raw_all == r0.reshape(-1)) & (z_all == d0.reshape(-1))
        same &= cache.unmoved(raw_all)
        hit &= ~same
        miss = np.flatnonzero(~(hit | same))
    else:
        miss = np.flatnonzero(~hit)
    normal[miss], valid[miss] = 0.0, False
    pix = np.flatnonzero(hit)
    if not len(pix):
        return normal_img, valid_img
    raw = raw_all[pix]
    # group pixels by (body, link): small keys sort with a radix sort, one slice per link
    key = (raw & 0xFFFFFF) * 64 + (raw >> 24)
    if key.max() > 0xFFFF:
        raise ValueError("body uid or link index too large for normals.compute")
    srt = np.argsort(key.astype(np.uint16), kind="stable")
    order, ks = pix[srt], key[srt]
    bounds = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1], True])
    P = _points(order, z_all[order], H, W, fx, fy, cx, cy)        # [3,N] camera frame, sorted order
    n = np.empty((len(order), 3), np.float32)
    ok = np.empty(len(order), bool)
    T_cw = np.linalg.inv(T_world_cam)
    meshes = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        r0 = int(raw_all[order[a]])
        u0, l0 = r0 & 0xFFFFFF, (r0 >> 24) - 1
        shapes = cache.get(u0, l0)
        if shapes is None:
            meshes.append((a, b))
            continue
        R_wl, t_wl = link_poses.get((u0, l0)) or link_pose(cid, u0, l0) if link_poses is not None \
            else link_pose(cid, u0, l0)
        d, n[a:b] = primitive_normals(shapes, T_cw[:3, :3] @ R_wl, T_cw[:3, :3] @ t_wl + T_cw[:3, 3],
                                      P[:, a:b])
        ok[a:b] = d < AGREE_M
    if meshes:
        sel = np.concatenate([np.arange(a, b) for a, b in meshes])
        pts = np.ascontiguousarray(P[:, sel].T)
        if mesh == "raycast":
            nn, good = _ray_normals(cid, K, T_world_cam, depth, raw_seg, order[sel], threads)
        else:
            nn, good = _depth_normals(depth, K, raw_seg, order[sel])
        nn = np.ascontiguousarray(nn, np.float32)
        bad = ~good
        nn[bad] = -pts[bad] / np.linalg.norm(pts[bad], axis=1, keepdims=True)   # back to the camera
        facing = nn[:, 0] * pts[:, 0] + nn[:, 1] * pts[:, 1] + nn[:, 2] * pts[:, 2]
        nn[facing > 0] *= -1                                   # face the camera
        _rows(n)[sel], ok[sel] = _rows(nn), good
    _rows(normal)[order] = _rows(n)
    valid[order] = ok
    return normal_img, valid_img


_RAYS: dict = {}


def _rows(a: np.ndarray) -> np.ndarray:
    """[N,3] float32 (C-contiguous) viewed as N 12-byte items: row scatters and gathers run about
    2.5x faster than on the float view."""
    return a.view("V12").reshape(-1)


def _ray_table(H, W, fx, fy, cx, cy) -> np.ndarray:
    """x/z and y/z of every pixel's ray, [2, H*W] float32, cached per image size and K."""
    key = (H, W, fx, fy, cx, cy)
    rays = _RAYS.get(key)
    if rays is None:
        v, u = np.divmod(np.arange(H * W), W)
        rays = np.stack([(u - cx) / fx, (v - cy) / fy]).astype(np.float32)
        if len(_RAYS) > 16:
            _RAYS.clear()
        _RAYS[key] = rays
    return rays


def _points(flat, z, H, W, fx, fy, cx, cy):
    """Camera-frame points [3,N] float32 (rows x, y, z) of flat pixel indices with z-depths z."""
    rays = _ray_table(H, W, fx, fy, cx, cy)
    P = np.empty((3, len(flat)), np.float32)
    P[0] = rays[0][flat] * z
    P[1] = rays[1][flat] * z
    P[2] = z
    return P


def _depth_normals(depth, K, raw_seg, pix):
    """(camera-frame normals [N,3], ok [N]) at flat pixel indices `pix` from
    z-buffer differences: central where both neighbours along an axis are usable, one-sided where
    one is; a neighbour is usable when it shows the same link at a continuous depth."""
    H, W = depth.shape
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    zf, rf = depth.reshape(-1), raw_seg.reshape(-1)
    rx, ry = _ray_table(H, W, fx, fy, cx, cy)
    z, lab = zf[pix], rf[pix]
    jump = np.float32(JUMP_PIXELS / fx) * z
    row, col = pix // W, pix % W

    def side(offset, inside):
        """Neighbour points as x, y, z component arrays; the pixel's own point where unusable."""
        j = np.where(inside, pix + offset, pix)
        zj = zf[j]
        usable = inside & (rf[j] == lab) & (np.abs(zj - z) < jump)
        j = np.where(usable, j, pix)
        zj = np.where(usable, zj, z)
        return rx[j] * zj, ry[j] * zj, zj, usable

    *right, ok_r = side(1, col < W - 1)
    *left, ok_l = side(-1, col > 0)
    *down, ok_d = side(W, row < H - 1)
    *up, ok_u = side(-W, row > 0)
    # cross(right - left, down - up), component-wise (np.cross on [N,3] is several times slower)
    ax, ay, az = (r - l for r, l in zip(right, left))
    bx, by, bz = (d - u for d, u in zip(down, up))
    nn = np.empty((len(pix), 3), np.float32)
    np.subtract(ay * bz, az * by, out=nn[:, 0])
    np.subtract(az * bx, ax * bz, out=nn[:, 1])
    np.subtract(ax * by, ay * bx, out=nn[:, 2])
    norm = np.sqrt(np.einsum("ij,ij->i", nn, nn))
    good = (ok_r | ok_l) & (ok_d | ok_u) & (norm > 0)
    nn /= np.maximum(norm, np.float32(1e-30))[:, None]
    return nn, good


def _ray_normals(cid, K, T, depth, raw_seg, pix, threads):
    """(camera-frame normals [N,3], ok [N]) at flat pixel indices `pix` from ray casts against the
    collision shapes; ok where the ray hits the same body within MESH_AGREE_M of the depth."""
    starts, ends = cams.pixel_rays(K, T, *depth.shape)
    frac, normals, uids = cams.cast(cid, starts[pix], ends[pix], threads)
    seg_uid = raw_seg.reshape(-1)[pix] & 0xFFFFFF
    good = (uids >= 0) & (np.abs(frac * cams.FAR - depth.reshape(-1)[pix]) < cams.MESH_AGREE_M) \
        & (uids == seg_uid)
    nn = normals @ T[:3, :3]
    norm = np.linalg.norm(nn, axis=1)
    good &= norm > 0
    return nn / np.maximum(norm, 1e-300)[:, None], good


def normals_and_valid(cid, K, T_world_cam, depth, raw_seg, threads=1, mode="geometry",
                      cache=None, previous=None, out=None, link_poses=None):
    """Camera-frame unit normals facing the camera and the trusted-geometry mask.

    mode: "geometry" (analytic per primitive, z-buffer differences on mesh links: see compute),
    "geometry_raycast" (analytic per primitive, ray casts on mesh links), "raycast" (every pixel
    ray cast) or "depth" (geometry.depth_to_normals on the linearised depth; every depth pixel valid).
    previous, out, link_poses: see compute (geometry modes only).
    """
    if mode == "depth":
        return geometry.depth_to_normals(depth, K), depth > 0
    if mode in ("geometry", "geometry_raycast"):
        return compute(cid, K, T_world_cam, depth, raw_seg, cache, threads,
                               mesh="raycast" if mode == "geometry_raycast" else "depth",
                               previous=previous, out=out, link_poses=link_poses)
    fallback = geometry.depth_to_normals(depth, K)
    z_ray, n_world, uids = cams.raycast(cid, K, T_world_cam, *depth.shape, threads=threads)
    seg_uid = np.where(raw_seg >= 0, raw_seg & ((1 << 24) - 1), -1)
    agree = (depth > 0) & (uids >= 0) & (np.abs(z_ray - depth) < cams.MESH_AGREE_M) & (uids == seg_uid)
    n_cam = n_world @ T_world_cam[:3, :3]           # R^T n, row-wise
    pts = geometry.backproject(depth, K)
    flip = np.sum(n_cam * pts, axis=-1) > 0          # face the camera
    n_cam[flip] *= -1
    normal = np.where(agree[..., None], n_cam, fallback).astype(np.float32)
    return normal, agree
