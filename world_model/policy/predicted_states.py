"""Predicted keyframes to the states an inverse dynamics policy acts on, from what the policy has at
run time only: the current observation's measured depth, K and camera pose.

A keyframe world model (world_model/diffusion/keyframes.py) predicts, per camera, RGB and relative
depth (0 = near, affine in metric depth: training normalises each clip's depth min-max) for its
frames; frame 0 is the conditioning frame, i.e. the current observation. So the affine map
relative -> metric is fitted on frame 0 against the measured depth (least squares over the pixels
where the measured depth is valid, `metrics.align_scale_shift`) and applied to the later frames;
a pixel mapped to zero or less depth is invalid (0). The cameras do not move in these scenes, so
each predicted view keeps the current view's K and T_world_cam. Predictions at the world model's
size are resized to the observation's (RGB bilinear, relative depth nearest, as first_frame.py
resizes depth). The states are then `State`s like any observed one: State.cloud() back-projects and
cuts them exactly as it does an observation (states.py); they carry no proprioception and no hand
pose (`robot` and `hand` None), as an oracle future keyframe does not either.

An RGB-only world model (the UniPi* twin) gives RGB alone: its states' depth is all invalid (no
cloud), which only an image model (image_id) can act on.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from dataengine.errors import InputError

from .states import State, View


@dataclass
class PredictedView:
    rgb: np.ndarray                 # [F, h, w, 3] uint8, frame 0 = the conditioning frame
    relative: np.ndarray | None     # [F, h, w] relative depth in [0, 1], 0 = near; None: RGB only


def fit_metric(relative_first: np.ndarray, measured: np.ndarray) -> tuple[float, float]:
    """(a, b) with a * relative + b ~ measured depth (metres) in least squares over the pixels
    where the measured depth is valid (> 0 and finite); InputError when fewer than two such pixels
    or the relative depth is flat there (no affine map is determined)."""
    from world_model.reconstruct.metrics import align_scale_shift

    ok = np.isfinite(measured) & (measured > 0) & np.isfinite(relative_first)
    if ok.sum() < 2 or np.ptp(relative_first[ok]) < 1e-6:
        raise InputError(f"the predicted first frame's relative depth is flat or the observation has "
                         f"{int(ok.sum())} valid depth pixels: no metric scale can be fitted")
    return align_scale_shift(relative_first, measured, ok)


def to_metric(relative: np.ndarray, a: float, b: float) -> np.ndarray:
    """Metric z-depth of a relative depth map: a * relative + b, 0 (invalid) where that is not > 0."""
    depth = (a * relative.astype(np.float64) + b).astype(np.float32)
    return np.where(depth > 0, depth, np.float32(0))


def predicted_states(views: dict[str, PredictedView], now: State) -> list[State]:
    """The plan: one State per predicted frame after the first (frames 1..F-1), each camera's depth
    mapped to metres against `now`'s measured depth, with `now`'s K and pose."""
    missing = [c for c in now.views if c not in views]
    if missing:
        raise InputError(f"the world model's prediction lacks the camera(s) {missing} the policy needs")
    frames = {len(v.rgb) for v in views.values()}
    if len(frames) != 1 or frames.pop() < 2:
        raise InputError(f"predicted views of {sorted({len(v.rgb) for v in views.values()})} frames: expected "
                         "one frame count of at least 2 (the first frame and a keyframe)")
    per_camera = {c: _camera_frames(views[c], obs) for c, obs in now.views.items()}
    F = len(next(iter(per_camera.values())))
    return [State({c: per_camera[c][t] for c in now.views}) for t in range(1, F)]


def _camera_frames(pred: PredictedView, obs: View) -> list[View]:
    H, W = obs.depth.shape
    rgb = [_resize(f, H, W, cv2.INTER_LINEAR) for f in pred.rgb]
    if pred.relative is None:                       # RGB only: no depth, no cloud
        return [View(f, np.zeros((H, W), np.float32), obs.K, obs.T_world_cam) for f in rgb]
    rel = [_resize(r.astype(np.float32), H, W, cv2.INTER_NEAREST) for r in pred.relative]
    a, b = fit_metric(rel[0], np.asarray(obs.depth, np.float32))
    return [View(f, to_metric(r, a, b), obs.K, obs.T_world_cam) for f, r in zip(rgb, rel)]


def _resize(image: np.ndarray, H: int, W: int, interpolation: int) -> np.ndarray:
    if image.shape[:2] == (H, W):
        return image
    return cv2.resize(image, (W, H), interpolation=interpolation)
