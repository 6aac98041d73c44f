"""Near/far planes for relative or disparity depth, fitted from the clip's own normals.

Relative depth r in [0, 1] maps to d = near (1 + r (rho - 1)) with rho = far / near (disparity:
1/d = (1/near) (1/rho + t (1 - 1/rho))). A global scale does not change the normals of the
back-projected surface, so the given normals fix rho and nothing else: for each candidate rho the
depth is back-projected, its normals are taken (dataengine.geometry.depth_to_normals) and compared
with the given ones; rho with the smallest median angle wins. near is the user's --near, or
far / rho from --far, or DEFAULT_NEAR (the scale of a clip without metric information is arbitrary).

Why it matters: with a wrong rho the given depth's slopes contradict the normals; integration then
follows the normals across parts that the depth separates and the regularisation (weak in the
RLBench preset) cannot hold them: a Panda arm came out ~35 % too deep with 0.5/2 m (rho 4) on a
TesserAct clip whose normals agree with rho ~1.5 (issue 18).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from dataengine.api import depth_to_normals, scale_intrinsics

from .depth_kind import unit_disparity

DEFAULT_NEAR = 1.0                                    # metres, when neither --near nor --far is given
RATIOS = np.geomspace(1.02, 40.0, 20)                 # coarse candidate far/near ratios (then refined)
FIT_WIDTH = 160                                       # frames are compared at about this width
FIT_FRAMES = 5                                        # evenly spaced frames of the clip


@dataclass(frozen=True)
class DepthRange:
    near: float
    far: float
    fitted: bool                      # True: the ratio came from the normals
    median_deg: float | None = None   # median angle between given normals and those of the mapped depth

    def as_dict(self) -> dict:
        return {"near": self.near, "far": self.far, "fitted": self.fitted,
                "normal_median_deg": self.median_deg}


def _small(depth, normal, valid, K):
    """Frames downsampled (area) to about FIT_WIDTH wide: less quantisation noise, faster."""
    H, W = depth.shape
    f = min(1.0, FIT_WIDTH / W)
    if f == 1.0:
        return depth, normal, valid, K
    w, h = max(8, round(W * f)), max(8, round(H * f))
    d = cv2.resize(depth.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
    n = cv2.resize(normal.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-9)
    ok = cv2.resize(valid.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
    return d, n, ok, scale_intrinsics(K, w / W, h / H)


def _mapped(unit, kind, ratio):
    """Depth with near = 1 from relative depth, or from disparity already normalised to [0, 1]."""
    if kind == "relative":
        return 1.0 + np.clip(unit, 0.0, 1.0) * (ratio - 1.0)
    return 1.0 / (1.0 / ratio + unit * (1.0 - 1.0 / ratio))


def _median_angle(depth, normal, valid, K, kind, ratio) -> float:
    angles = []
    for d, n, ok in zip(depth, normal, valid):
        m = depth_to_normals(_mapped(d, kind, ratio), K)
        use = ok & (np.linalg.norm(m, axis=-1) > 0.5)
        cos = np.clip(np.sum(m[use] * n[use], axis=-1), -1.0, 1.0)
        angles.append(np.degrees(np.arccos(cos)))
    return float(np.median(np.concatenate(angles))) if angles else float("nan")


def fit_ratio(depth, normal, K, kind="relative", valid=None, ratios=RATIOS) -> tuple[float, float]:
    """(far/near ratio, median angle in degrees) that best explains the normals [T,H,W,3] (OpenCV,
    facing the camera) by the relative/disparity depth [T,H,W]; one ratio for the whole clip (a
    ratio per frame would make the clip flicker in depth)."""
    if kind not in ("relative", "disparity"):
        raise ValueError(f"only relative or disparity depth has a range to fit, got {kind!r}")
    T = depth.shape[0]
    pick = np.unique(np.rint(np.linspace(0, T - 1, min(T, FIT_FRAMES))).astype(int))
    valid = np.ones(depth.shape, bool) if valid is None else valid
    valid = valid & (np.linalg.norm(normal, axis=-1) > 0.5)
    if kind == "disparity":    # its range over the whole clip, as depth_kind.to_metric takes it
        depth = unit_disparity(depth, valid)
    small = [_small(depth[t], normal[t], valid[t], K) for t in pick]
    d, n, ok = (np.stack([s[i] for s in small]) for i in range(3))
    Ks = small[0][3]
    score = lambda r: _median_angle(d, n, ok, Ks, kind, r)  # noqa: E731
    scores = np.array([score(r) for r in ratios])
    best = int(np.nanargmin(scores))
    # Refine between the best candidate's neighbours (the score is smooth in log rho).
    lo, hi = ratios[max(best - 1, 0)], ratios[min(best + 1, len(ratios) - 1)]
    fine = np.geomspace(lo, hi, 9)
    fine_scores = np.array([score(r) for r in fine])
    j = int(np.nanargmin(fine_scores))
    return float(fine[j]), float(fine_scores[j])


def choose_range(depth, normal, K, kind, near=None, far=None, valid=None) -> DepthRange:
    """near/far as given, or the ratio fitted from the normals with whichever plane was given (or
    DEFAULT_NEAR) fixing the scale."""
    if near is not None and far is not None:
        if not 0 < near < far:
            raise ValueError(f"need 0 < near < far, got near={near}, far={far}")
        return DepthRange(near, far, fitted=False)
    for name, v in (("near", near), ("far", far)):
        if v is not None and v <= 0:
            raise ValueError(f"{name} must be positive, got {v}")
    ratio, deg = fit_ratio(depth, normal, K, kind, valid)
    if far is not None:
        return DepthRange(far / ratio, far, True, deg)
    near = DEFAULT_NEAR if near is None else near
    return DepthRange(near, near * ratio, True, deg)
