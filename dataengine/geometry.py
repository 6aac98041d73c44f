"""Camera geometry as pure, shape-checked numpy functions.

Conventions (docs/format.md): OpenCV camera axes (x right, y down, z forward); integer pixel centres,
u = column, v = row; K = [[fx,0,cx],[0,fy,cy],[0,0,1]]; depth is z-depth in metres, 0 = invalid;
normals are unit vectors in the camera frame facing the camera (n . X_cam < 0);
T_world_cam maps camera points to the world.
"""

from __future__ import annotations

import numpy as np


def _check_depth_K(depth: np.ndarray, K: np.ndarray) -> None:
    if depth.ndim != 2:
        raise ValueError(f"depth must be [H,W], got shape {depth.shape}")
    if K.shape != (3, 3):
        raise ValueError(f"K must be [3,3], got shape {K.shape}")


def pixel_grid(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) float64 grids of integer pixel centres, each [H,W]."""
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    return u, v


def backproject(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Camera-frame points [H,W,3] from z-depth [H,W] and intrinsics K (zeros where depth is 0)."""
    _check_depth_K(depth, K)
    u, v = pixel_grid(*depth.shape)
    z = depth.astype(np.float64)
    x = (u - K[0, 2]) / K[0, 0] * z
    y = (v - K[1, 2]) / K[1, 1] * z
    return np.stack([x, y, z], axis=-1)


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 rigid transform to points [...,3]."""
    if T.shape != (4, 4) or points.shape[-1] != 3:
        raise ValueError(f"expected T [4,4] and points [...,3], got {T.shape} and {points.shape}")
    return points @ T[:3, :3].T + T[:3, 3]


def project(points_cam: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixel coordinates [...,2] (u, v) of camera-frame points [...,3]."""
    if points_cam.shape[-1] != 3:
        raise ValueError(f"points must be [...,3], got {points_cam.shape}")
    z = points_cam[..., 2]
    u = K[0, 0] * points_cam[..., 0] / z + K[0, 2]
    v = K[1, 1] * points_cam[..., 1] / z + K[1, 2]
    return np.stack([u, v], axis=-1)


def depth_to_normals(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Camera-frame unit normals [H,W,3] from metric z-depth [H,W], facing the camera.

    The operator (documented in docs/format.md): back-project, then at each pixel take the cross product
    of central differences of the 3D points along u and v, falling back to one-sided differences next to
    invalid pixels and image borders (the spirit of DSINE's depth2normal, which also uses the 3D points).
    Pixels whose neighbourhood has no valid pair in u or in v get a zero normal.
    """
    _check_depth_K(depth, K)
    P = backproject(depth, K)
    valid = depth > 0
    du = _finite_difference(P, valid, axis=1)
    dv = _finite_difference(P, valid, axis=0)
    n = np.cross(du, dv)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    ok = (norm[..., 0] > 0) & valid
    n = np.where(ok[..., None], n / np.maximum(norm, 1e-300), 0.0)
    # Orient towards the camera: n . X < 0.
    flip = np.sum(n * P, axis=-1) > 0
    n[flip] *= -1
    return n.astype(np.float32)


def _finite_difference(P: np.ndarray, valid: np.ndarray, axis: int) -> np.ndarray:
    """Central difference of P along axis where both neighbours are valid, else one-sided, else 0."""
    fwd = np.zeros_like(P)
    bwd = np.zeros_like(P)
    fwd_ok = np.zeros(valid.shape, bool)
    bwd_ok = np.zeros(valid.shape, bool)
    sl = lambda a, b: tuple(slice(a, b) if i == axis else slice(None) for i in range(2))  # noqa: E731
    fwd[sl(0, -1)] = P[sl(1, None)] - P[sl(0, -1)]
    fwd_ok[sl(0, -1)] = valid[sl(1, None)] & valid[sl(0, -1)]
    bwd[sl(1, None)] = P[sl(1, None)] - P[sl(0, -1)]
    bwd_ok[sl(1, None)] = valid[sl(1, None)] & valid[sl(0, -1)]
    both = fwd_ok & bwd_ok
    out = np.where(both[..., None], 0.5 * (fwd + bwd), 0.0)
    out = np.where((fwd_ok & ~both)[..., None], fwd, out)
    out = np.where((bwd_ok & ~both)[..., None], bwd, out)
    return out


def normals_to_opengl(normals: np.ndarray) -> np.ndarray:
    """OpenCV camera-frame normals -> OpenGL/Marigold/BiNI convention (x right, y up, z to viewer)."""
    if normals.shape[-1] != 3:
        raise ValueError(f"normals must be [...,3], got {normals.shape}")
    return normals * np.array([1.0, -1.0, -1.0], dtype=normals.dtype)


def normals_from_opengl(normals: np.ndarray) -> np.ndarray:
    """Inverse of normals_to_opengl (the map is its own inverse)."""
    return normals_to_opengl(normals)


def intrinsics_from_fov(width: int, height: int, fov_y_deg: float, cx: float | None = None,
                        cy: float | None = None) -> np.ndarray:
    """K for a pinhole with vertical field of view fov_y_deg and square pixels."""
    fy = 0.5 * height / np.tan(np.deg2rad(fov_y_deg) / 2)
    cx = (width - 1) / 2 if cx is None else cx
    cy = (height - 1) / 2 if cy is None else cy
    return np.array([[fy, 0, cx], [0, fy, cy], [0, 0, 1]], dtype=np.float64)


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """T_world_cam [4,4] for an OpenCV camera at eye looking at target (world z up by default)."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: viewing direction is parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def scale_intrinsics(K: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """K after resizing an image by (sx, sy), with integer-pixel-centre convention."""
    K2 = K.astype(np.float64).copy()
    K2[0, 0] *= sx
    K2[1, 1] *= sy
    K2[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
    K2[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
    return K2


def crop_intrinsics(K: np.ndarray, left: int, top: int) -> np.ndarray:
    """K after cropping an image starting at pixel (left, top)."""
    K2 = K.astype(np.float64).copy()
    K2[0, 2] -= left
    K2[1, 2] -= top
    return K2
