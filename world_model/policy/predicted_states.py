"""Predicted keyframes to the states an inverse dynamics policy acts on, from what the policy has at
run time only: the current observation's measured depth, K and camera pose.

A keyframe world model (world_model/diffusion/keyframes.py) predicts, per camera, RGB and relative
depth (0 = near, affine in metric depth: training normalises each clip's depth min-max) for its
frames; frame 0 is the conditioning frame, i.e. the current observation. So the affine map
relative -> metric is fitted on frame 0 against the measured depth (least squares over the pixels
where the measured depth is valid, `metrics.align_scale_shift`) and applied to the later frames;
a pixel mapped to zero or less depth is invalid (0). With `keep_static` (the planner's default),
the pixels where a predicted frame matches the predicted first frame (static_mask) take the
observation's own RGB and depth at full resolution: the model predicts no change there, and the
observation is sharper than a prediction at the model's (smaller) size resized up, whose blocky
depth edges put points in mid-air. The cameras do not move in these scenes, so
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

from dataengine.api import InputError

from .states import State, View


STATIC_RGB = 12              # of 255: what a predicted frame may differ from the first and count as unchanged
STATIC_RELATIVE = 0.02       # of the relative depth range (~1 cm over a 0.5 m table scene)


@dataclass
class PredictedView:
    rgb: np.ndarray                 # [F, h, w, 3] uint8, frame 0 = the conditioning frame
    relative: np.ndarray | None     # [F, h, w] relative depth in [0, 1], 0 = near; None: RGB only


def fit_metric(relative_first: np.ndarray, measured: np.ndarray) -> tuple[float, float]:
    """(a, b) with a * relative + b ~ measured depth (metres) in least squares over the pixels
    where the measured depth is valid (> 0 and finite); InputError when fewer than two such pixels
    or the relative depth is flat there (no affine map is determined)."""
    from world_model.common.metrics import align_scale_shift

    ok = np.isfinite(measured) & (measured > 0) & np.isfinite(relative_first)
    if ok.sum() < 2 or np.ptp(relative_first[ok]) < 1e-6:
        raise InputError(f"the predicted first frame's relative depth is flat or the observation has "
                         f"{int(ok.sum())} valid depth pixels: no metric scale can be fitted")
    return align_scale_shift(relative_first, measured, ok)


def to_metric(relative: np.ndarray, a: float, b: float) -> np.ndarray:
    """Metric z-depth of a relative depth map: a * relative + b, 0 (invalid) where that is not > 0."""
    depth = (a * relative.astype(np.float64) + b).astype(np.float32)
    return np.where(depth > 0, depth, np.float32(0))


def predicted_states(views: dict[str, PredictedView], now: State, keep_static: bool = False) -> list[State]:
    """The plan: one State per predicted frame after the first (frames 1..F-1), each camera's depth
    mapped to metres against `now`'s measured depth, with `now`'s K and pose. `keep_static`: where a
    predicted frame does not differ from the predicted first frame (static_mask), the observation's
    own RGB and depth at its full resolution instead of the resized prediction."""
    missing = [c for c in now.views if c not in views]
    if missing:
        raise InputError(f"the world model's prediction lacks the camera(s) {missing} the policy needs")
    frames = {len(v.rgb) for v in views.values()}
    if len(frames) != 1 or frames.pop() < 2:
        raise InputError(f"predicted views of {sorted({len(v.rgb) for v in views.values()})} frames: expected "
                         "one frame count of at least 2 (the first frame and a keyframe)")
    per_camera = {c: _camera_frames(views[c], obs, keep_static) for c, obs in now.views.items()}
    F = len(next(iter(per_camera.values())))
    return [State({c: per_camera[c][t] for c in now.views}) for t in range(1, F)]


def _camera_frames(pred: PredictedView, obs: View, keep_static: bool) -> list[View]:
    H, W = obs.depth.shape
    rgb = [_resize(f, H, W, cv2.INTER_LINEAR) for f in pred.rgb]
    static = [_resize(m.astype(np.uint8), H, W, cv2.INTER_NEAREST).astype(bool) if keep_static else None
              for m in static_mask(pred)]
    rgb = [f if m is None else np.where(m[..., None], obs.rgb, f) for f, m in zip(rgb, static)]
    if pred.relative is None:                       # RGB only: no depth, no cloud
        return [View(f, np.zeros((H, W), np.float32), obs.K, obs.T_world_cam) for f in rgb]
    rel = [_resize(r.astype(np.float32), H, W, cv2.INTER_NEAREST) for r in pred.relative]
    a, b = fit_metric(rel[0], np.asarray(obs.depth, np.float32))
    depth = [to_metric(r, a, b) for r in rel]
    depth = [d if m is None else np.where(m, np.asarray(obs.depth, np.float32), d) for d, m in zip(depth, static)]
    return [View(f, d, obs.K, obs.T_world_cam) for f, d in zip(rgb, depth)]


def static_mask(pred: PredictedView) -> np.ndarray:
    """[F, h, w] bool: the pixels of each predicted frame that match the predicted first frame (RGB
    within STATIC_RGB of 255 per channel, relative depth within STATIC_RELATIVE): the model says
    nothing there moved, so the observation itself is the better picture of it."""
    rgb = pred.rgb.astype(np.int16)
    same = np.abs(rgb - rgb[:1]).max(axis=-1) <= STATIC_RGB
    if pred.relative is not None:
        same &= np.abs(pred.relative - pred.relative[:1]) <= STATIC_RELATIVE
    return same


def _resize(image: np.ndarray, H: int, W: int, interpolation: int) -> np.ndarray:
    if image.shape[:2] == (H, W):
        return image
    return cv2.resize(image, (W, H), interpolation=interpolation)
