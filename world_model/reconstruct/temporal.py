"""4D scene reconstruction: frame-by-frame normal integration with the paper's temporal terms.

For frame i (from the first), on log-depth z:
    L_s (bilateral normal integration)
  + lambda_cd |M_d (z - log D^{i->(i-1)})|^2 + lambda_cb |M_b (z - log D^{i->(i-1)})|^2   (consistency)
  + lambda_rd |M_d (z - log D^i)|^2 + lambda_rb |M_b (z - log D^i)|^2                     (regularisation)
with D^{i->(i-1)} the previous refined depth warped along the backward flow and D^i the given depth
(converted to metric first). Initialised with the given depth, as in the paper.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field

import numpy as np

from .bini import BiniProblem, solve_bini
from .depth_kind import to_metric
from .flow import backward_flows, motion_masks, warp_depth
from .pointcloud import frame_points
from .presets import TemporalWeights, get_preset


@dataclass
class ClipResult:
    depth: np.ndarray                       # [T,H,W] refined metric depth (0 = invalid)
    points: list = field(default_factory=list)   # per frame [N,3] float32 world points
    colors: list = field(default_factory=list)   # per frame [N,3] uint8
    dynamic: np.ndarray | None = None       # [T,H,W] bool
    background: np.ndarray | None = None    # [T,H,W] bool
    seconds_per_frame: list = field(default_factory=list)
    iterations: list = field(default_factory=list)        # IRLS iterations per frame
    cg_iterations: list = field(default_factory=list)     # CG iterations per frame, all IRLS steps


def _check_clip(rgb, depth, normal, K, T_world_cam):
    T, H, W = depth.shape
    if rgb.shape != (T, H, W, 3) or normal.shape != (T, H, W, 3) or K.shape != (3, 3):
        raise ValueError(f"expected rgb/normal [T,H,W,3] and K [3,3] for depth {depth.shape}, got "
                         f"{rgb.shape}, {normal.shape}, {K.shape}")
    if T_world_cam.shape != (T, 4, 4):
        raise ValueError(f"T_world_cam must be [T,4,4], got {T_world_cam.shape}")


def _frame_terms(w: TemporalWeights, dyn, bg, given, warped, use_consistency, use_regularisation):
    """Per-pixel weight and log-depth target of the data terms of one frame ([H,W] each)."""
    lam = np.zeros(given.shape)
    acc = np.zeros(given.shape)
    if use_consistency and warped is not None:
        ok = warped > 0
        for m, l in ((dyn, w.lambda_cd), (bg, w.lambda_cb)):
            wt = l * (m & ok)
            lam += wt
            acc += wt * np.log(np.where(ok, warped, 1.0))
    if use_regularisation:
        for m, l in ((dyn, w.lambda_rd), (bg, w.lambda_rb)):
            wt = l * m
            lam += wt
            acc += wt * np.log(given)
    return lam, np.where(lam > 0, acc / np.maximum(lam, 1e-300), 0.0)


# A warped previous depth this far (in log-depth) from the frame's own given depth is taken to be a
# wrong correspondence (an occluder and what it covers), not a depth error: 0.15 is ~16 %, beyond
# what scale flicker and noise of a depth estimate do, well short of a step to the background.
MAX_CONSISTENCY_GAP = 0.15


def _consistency_target(prev_refined, back, known, given, max_gap=MAX_CONSISTENCY_GAP):
    """D^{i->(i-1)}, dropped (0) where the flow has no counterpart or it contradicts the given depth."""
    warped = np.where(known, warp_depth(prev_refined, back), 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        gap = np.abs(np.log(warped / given))
    return np.where((warped > 0) & (given > 0) & (gap <= max_gap), warped, 0.0)


def refine_frame(normal, mask, K, given, lam, target, weights: TemporalWeights, start=None, **solver):
    """One frame's solve from start (default: the given depth); returns the BiniResult."""
    problem = BiniProblem(normal, mask, K)
    z0 = np.log((given if start is None else start)[mask])
    return solve_bini(problem, k=weights.k, z0=z0, lam=lam[mask], target=target[mask], **solver)


# The solver settings before issue 18's speed work (BiNI's stopping rule, inner CG to 1e-4):
# reconstruct_clip(..., **SOLVER_PAPER) is the baseline of benchmarks/reconstruct_real.py. The default
# since stops IRLS at a relative energy change of 1e-3 with inner CG to 1e-3: about half the IRLS and
# 40 % of the CG iterations at a small accuracy cost (docs/results/reconstruct_real.md). solve_bini itself
# keeps 1e-4: on DiLiGenT, without data terms, inexact solves pick worse local minima. init="previous"
# (warm start) saves more iterations but costs accuracy (the previous frame's errors and
# discontinuities carry over), so it is not the default.
SOLVER_PAPER = dict(init="given", tol=1e-4, cg_rtol=1e-4)
DEFAULT_SOLVER = dict(tol=1e-3, cg_rtol=1e-3)


def one_blas_thread():
    """PCG's dot products and the multigrid's dense bottom solve are small: with BLAS threads on a busy
    2-core machine they ran many times slower, so the solve uses one."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:          # a transitive dependency (scikit-learn); without it, no limit
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")


def reconstruct_clip(rgb, depth, normal, K, T_world_cam, flow=None, flow_backward=None,
                     depth_kind="metric",
                     preset="rlbench", near=None, far=None, reference_depth=None,
                     valid=None, use_consistency=True, use_regularisation=True,
                     make_points=True, on_frame=None, init="given", **solver) -> ClipResult:
    """Refine a clip's depth with normals and flow, and build its 4D point cloud.

    rgb [T,H,W,3] uint8; depth [T,H,W] of depth_kind ("metric", "relative", "disparity": see
    depth_kind.py, near/far or reference_depth make it metric); normal [T,H,W,3] camera frame
    (OpenCV, facing the camera); K [3,3]; T_world_cam [T,4,4]; flow [T,H,W,2] forward flow
    (t -> t+1), flow_backward [T,H,W,2] backward flow (t -> t-1; used as it is when given), or
    neither for DIS flow on the RGB. Forward flow is inverted by z-buffered splatting with the
    given depth; pixels without a previous-frame counterpart get no consistency term.
    preset: "rt1", "bridge", "rlbench" or weights. on_frame(i, seconds, iterations) is called after
    each frame (progress). init: IRLS starts from the "given" depth (the paper) or, where the
    consistency target exists, from the "previous" refined frame warped along the flow; solver:
    solve_bini's options (tol and cg_rtol default to DEFAULT_SOLVER here; SOLVER_PAPER is the paper's).
    """
    solver = {**DEFAULT_SOLVER, **solver}
    if init not in ("given", "previous"):
        raise ValueError(f"init must be 'given' or 'previous', got {init!r}")
    _check_clip(rgb, depth, normal, K, T_world_cam)
    w = get_preset(preset)
    given_all = to_metric(depth, depth_kind, near, far, reference_depth, valid)
    back, known = backward_flows(rgb, flow, given_all, flow_backward)
    dyn, bg = motion_masks(back, w.flow_threshold)
    ok_all = (given_all > 0) & (np.linalg.norm(normal, axis=-1) > 0.5)
    if valid is not None:
        ok_all &= valid
    out = ClipResult(np.zeros(depth.shape), dynamic=dyn, background=bg)
    with one_blas_thread():
        for i in range(depth.shape[0]):
            t0 = time.perf_counter()
            given = np.where(ok_all[i], given_all[i], 1.0)
            warped = _consistency_target(out.depth[i - 1], back[i], known[i], given_all[i]) if i else None
            lam, target = _frame_terms(w, dyn[i], bg[i], given, warped, use_consistency, use_regularisation)
            start = np.where(warped > 0, warped, given) if init == "previous" and warped is not None else None
            res = refine_frame(normal[i], ok_all[i], K, given, lam, target, w, start=start, **solver)
            out.depth[i], its = res.depth, res.iterations
            out.iterations.append(its)
            out.cg_iterations.append(res.cg_iterations)
            if make_points:
                p, c = frame_points(out.depth[i], K, T_world_cam[i], rgb[i])
                out.points.append(p)
                out.colors.append(c)
            out.seconds_per_frame.append(time.perf_counter() - t0)
            if on_frame is not None:
                on_frame(i, out.seconds_per_frame[-1], its)
    return out
