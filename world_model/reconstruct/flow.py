"""Optical flow for the temporal terms: DIS flow, forward-flow inversion, backward warping, masks.

Flow conventions: the data engine stores forward flow F[t] (t -> t+1, pixels, at frame t's pixels).
The paper's consistency term needs, for every pixel x of frame i, where it was in frame i-1; here
that is the backward flow B_i(x) = x_{i-1} - x, so D^{i->(i-1)}(x) = D^{i-1}(x + B_i(x)).
"""

from __future__ import annotations

import cv2
import numpy as np


def dis_flow(src_rgb: np.ndarray, dst_rgb: np.ndarray) -> np.ndarray:
    """Dense flow [H,W,2] from src to dst (uint8 RGB [H,W,3]) with OpenCV's DIS (medium preset)."""
    if src_rgb.shape != dst_rgb.shape or src_rgb.ndim != 3:
        raise ValueError(f"images must be [H,W,3] of one shape, got {src_rgb.shape}, {dst_rgb.shape}")
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    a = cv2.cvtColor(src_rgb, cv2.COLOR_RGB2GRAY)
    b = cv2.cvtColor(dst_rgb, cv2.COLOR_RGB2GRAY)
    try:
        return dis.calc(a, b, None).astype(np.float32)
    except cv2.error as exc:   # e.g. frames too small for its patch pyramid
        raise ValueError(f"DIS optical flow failed on {a.shape[0]}x{a.shape[1]} frames "
                         f"({str(exc).strip().splitlines()[-1]})") from None


def sample(image: np.ndarray, flow: np.ndarray, interpolation=cv2.INTER_LINEAR) -> np.ndarray:
    """image[x + flow(x)] for image [H,W] or [H,W,C] (zeros outside)."""
    H, W = flow.shape[:2]
    u, v = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
    return cv2.remap(image.astype(np.float32), u + flow[..., 0], v + flow[..., 1], interpolation,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def invert_forward_flow(forward: np.ndarray, iterations: int = 5) -> np.ndarray:
    """Backward flow B [H,W,2] of the next frame from forward flow F of this one: B(x) = -F(x + B(x)).

    Fixed-point iteration from B = -F; exact for translations, good for smooth motion.
    """
    if forward.ndim != 3 or forward.shape[-1] != 2:
        raise ValueError(f"flow must be [H,W,2], got {forward.shape}")
    back = -forward.astype(np.float32)
    for _ in range(iterations):
        back = -sample(forward, back)
    return back


def splat_backward_flow(forward: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(backward flow B [H,W,2] of the next frame, known [H,W]) from forward flow F and depth [H,W] of
    this frame, by z-buffered forward splatting.

    Every pixel p with depth lands at round(p + F(p)); where several land on one pixel the nearest
    wins (a moving occluder hides what it moves over: the fixed-point inversion cannot tell those
    two surfaces apart and often returns the occluded one's flow), and B there is -F(p). Pixels
    nothing lands on (uncovered by a moving occluder, or gaps where a surface stretches) get the
    fixed-point estimate and known = False: they have no trustworthy previous-frame counterpart.
    """
    if forward.shape != depth.shape + (2,):
        raise ValueError(f"flow {forward.shape} does not match depth {depth.shape}")
    H, W = depth.shape
    v, u = np.mgrid[0:H, 0:W]
    tu = np.rint(u + forward[..., 0]).astype(np.int64)
    tv = np.rint(v + forward[..., 1]).astype(np.int64)
    src = np.flatnonzero((depth > 0) & (tu >= 0) & (tu < W) & (tv >= 0) & (tv < H))
    src = src[np.argsort(-depth.ravel()[src], kind="stable")]      # far first: near ones overwrite
    back = invert_forward_flow(forward).reshape(-1, 2)
    known = np.zeros(H * W, bool)
    target = tv.ravel()[src] * W + tu.ravel()[src]
    back[target] = -forward.reshape(-1, 2)[src]
    known[target] = True
    return back.reshape(H, W, 2), known.reshape(H, W)


def backward_flows(rgb: np.ndarray, flow: np.ndarray | None = None, depth: np.ndarray | None = None,
                   flow_backward: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(backward flows [T,H,W,2] with B[0] = 0, known [T,H,W]): stored backward flow as it is, else
    stored forward flow inverted (z-buffered splatting with depth [T,H,W], fixed-point without),
    else DIS on the RGB (computed backwards, so it needs no inversion). known marks pixels whose
    previous-frame counterpart is trustworthy (False on frame 0 and where splatting left a hole)."""
    T = rgb.shape[0]
    out = np.zeros(rgb.shape[:3] + (2,), np.float32)
    known = np.ones(rgb.shape[:3], bool)
    known[0] = False
    for i in range(1, T):
        if flow_backward is not None:
            out[i] = flow_backward[i]
        elif flow is not None and depth is not None:
            out[i], known[i] = splat_backward_flow(flow[i - 1], depth[i - 1])
        elif flow is not None:
            out[i] = invert_forward_flow(flow[i - 1])
        else:
            out[i] = dis_flow(rgb[i], rgb[i - 1])
    return out, known


def warp_depth(prev_depth: np.ndarray, back: np.ndarray, max_log_spread: float = 0.02) -> np.ndarray:
    """D^{i->(i-1)}: the previous frame's depth sampled along backward flow (0 where unknown).

    Bilinear sampling is accurate on surfaces but invents depths across discontinuities, so pixels
    where it disagrees with nearest-neighbour sampling (or touch invalid depth) are dropped.
    """
    lin = sample(prev_depth, back)
    near = sample(prev_depth, back, cv2.INTER_NEAREST)
    valid = sample((prev_depth > 0).astype(np.float32), back) > 0.999
    with np.errstate(divide="ignore", invalid="ignore"):
        ok = valid & (near > 0) & (np.abs(np.log(np.maximum(lin, 1e-12) / np.maximum(near, 1e-12)))
                                   < max_log_spread)
    return np.where(ok, lin, 0.0)


def motion_masks(back: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """(dynamic [T,H,W], background [T,H,W]) from backward flows, after the paper's definitions.

    static_i = |F_i| <= c, dynamic_i = not static_i, background_i = static_i and static_{i-1}.
    Frame 0 has no flow of its own: it takes frame 1's static mask.
    """
    static = np.linalg.norm(back, axis=-1) <= threshold
    if static.shape[0] > 1:
        static[0] = static[1]
    prev = np.concatenate([static[:1], static[:-1]], axis=0)
    return ~static, static & prev
