"""Exact optical flow of a rendered PyBullet clip: every visible point rides on a rigid link.

A pixel of frame t shows a point X on link (uid, link) (PyBullet's segmentation says which). With the
link's world pose (R_t, p_t) at t and (R_s, p_s) at frame s, the point is at R_s R_t^T (X - p_t) + p_s
at s; projecting it with camera s gives where the pixel goes. Links that are not in `poses` (the
static table, floor and walls) keep X. That is the flow of the scene, not of the image: a point that
gets occluded at s still has a flow, and `visible` says whether frame s actually shows it there
(inside the image, in front of the camera, and its depth agrees with frame s's depth map).
"""

from __future__ import annotations

import numpy as np

from ...geometry import backproject, project, transform_points

# Depth agreement for visibility: 1 % of the depth plus 2 mm (z-buffer quantisation and the
# nearest-pixel lookup on slanted surfaces stay inside it; an occluder in front is far outside).
VISIBLE_REL, VISIBLE_ABS = 0.01, 0.002


def link_code(uid: int, link: int) -> int:
    """The value PyBullet's segmentation mask stores for (uid, link): uid + (link + 1) << 24."""
    return uid + ((link + 1) << 24)


def rigid_flow(depth: np.ndarray, raw_seg: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray,
               T_world_cam_s: np.ndarray, poses: dict, poses_s: dict,
               depth_s: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(flow [H,W,2] float32 in pixels from frame t to frame s, visible [H,W] bool).

    depth/raw_seg: frame t's metric z-depth and raw PyBullet segmentation [H,W]; poses / poses_s:
    (uid, link) -> (R [3,3], p [3]) world poses of the moving links at t and s (any frame fixed to
    the link, the same at both); depth_s: frame s's depth for the visibility test (None: skipped,
    visible = in front of the camera and inside the image). Pixels with depth 0 get flow 0, not visible.
    """
    if raw_seg.shape != depth.shape:
        raise ValueError(f"segmentation {raw_seg.shape} does not match depth {depth.shape}")
    X = transform_points(T_world_cam, backproject(depth, K))           # [H,W,3] world points
    moved = _move_links(X.reshape(-1, 3), raw_seg.ravel(), poses, poses_s).reshape(X.shape)
    cam_s = transform_points(np.linalg.inv(T_world_cam_s), moved)
    H, W = depth.shape
    v, u = np.mgrid[0:H, 0:W]
    z_s = cam_s[..., 2]
    ok = (depth > 0) & (z_s > 1e-6)
    uv = project(np.where(ok[..., None], cam_s, (0.0, 0.0, 1.0)), K)
    flow = np.where(ok[..., None], uv - np.stack([u, v], -1), 0.0)
    ui, vi = np.rint(uv[..., 0]).astype(np.int64), np.rint(uv[..., 1]).astype(np.int64)
    visible = ok & (ui >= 0) & (ui < W) & (vi >= 0) & (vi < H)
    if depth_s is not None:
        seen = depth_s[vi.clip(0, H - 1), ui.clip(0, W - 1)]
        visible &= np.abs(seen - z_s) <= VISIBLE_REL * z_s + VISIBLE_ABS
    return flow.astype(np.float32), visible


def _move_links(X: np.ndarray, codes: np.ndarray, poses: dict, poses_s: dict) -> np.ndarray:
    """World points X [N,3] moved with the link each one is on (codes [N]: raw segmentation)."""
    if not poses:
        return X.copy()
    keys = list(poses)
    key_codes = np.array([link_code(*k) for k in keys], np.int64)
    order = np.argsort(key_codes)
    sorted_codes = key_codes[order]
    # X_s = R_s R_t^T (X - p_t) + p_s = A X + c, one (A, c) per moving link
    A = np.stack([poses_s[k][0] @ poses[k][0].T for k in keys])
    c = np.stack([poses_s[k][1] - a @ poses[k][1] for k, a in zip(keys, A)])
    A, c = A[order], c[order]
    slot = np.minimum(np.searchsorted(sorted_codes, codes), len(keys) - 1)
    on_link = np.flatnonzero(sorted_codes[slot] == codes)                 # pixels on moving links
    out = X.copy()
    k = slot[on_link]
    out[on_link] = np.einsum("nij,nj->ni", A[k], X[on_link]) + c[k]
    return out


def clip_flows(depth: np.ndarray, raw_seg: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray,
               poses: list[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(forward [T,H,W,2], backward [T,H,W,2], forward_visible [T,H,W]) for a whole clip; the last
    forward and the first backward flow are zero (and the last frame's mask False), as the format says."""
    T = depth.shape[0]
    fwd = np.zeros(depth.shape + (2,), np.float32)
    bwd = np.zeros_like(fwd)
    vis = np.zeros(depth.shape, bool)
    for t in range(T - 1):
        fwd[t], vis[t] = rigid_flow(depth[t], raw_seg[t], K, T_world_cam[t], T_world_cam[t + 1],
                                    poses[t], poses[t + 1], depth[t + 1])
        bwd[t + 1], _ = rigid_flow(depth[t + 1], raw_seg[t + 1], K, T_world_cam[t + 1],
                                   T_world_cam[t], poses[t + 1], poses[t])
    return fwd, bwd, vis
