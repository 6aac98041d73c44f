"""In-memory episode: what sources produce and annotators enrich, before it is split into samples.

Arrays are channel-last numpy (as images are); the loader turns them channel-first tensors.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .modalities import TABLE

DEPTH_KINDS = ("metric", "relative", "disparity")


@dataclass
class CameraClip:
    """One camera's frames of one episode. Shapes use T frames of H x W pixels."""

    name: str
    rgb: np.ndarray                    # [T,H,W,3] uint8
    K: np.ndarray                      # [3,3] float64, pixels
    T_world_cam: np.ndarray            # [T,4,4] float64, world <- camera (OpenCV axes)
    depth: np.ndarray | None = None    # [T,H,W] float32, metres (metric) or [0,1] (relative)
    depth_kind: str = "metric"         # one of DEPTH_KINDS
    normal: np.ndarray | None = None   # [T,H,W,3] float32, camera frame, facing the camera
    flow: np.ndarray | None = None     # [T,H,W,2] float32, forward flow t -> t+1 in pixels (last = 0)
    segmentation: np.ndarray | None = None  # [T,H,W] int32 instance ids
    segmentation_labels: dict[int, str] = field(default_factory=dict)
    valid: np.ndarray | None = None    # [T,H,W] bool: pixels with trusted geometry
    flow_backward: np.ndarray | None = None  # [T,H,W,2] float32, backward flow t -> t-1 (first = 0)
    flow_valid: np.ndarray | None = None     # [T,H,W] bool: forward flow trusted (estimated: fwd-bwd
    #                                          check; exact PyBullet flow: visible at t+1)
    provenance: dict[str, Any] = field(default_factory=dict)  # per-modality estimator identity

    @property
    def num_frames(self) -> int:
        return int(self.rgb.shape[0])

    def check(self, where: str) -> None:
        """Raise ValueError naming `where` and the field when shapes or dtypes are inconsistent."""
        T, H, W = self.rgb.shape[:3]
        expect = {m.name: (m.shape(T, H, W), None) for m in TABLE}
        expect.update({"rgb": ((T, H, W, 3), np.uint8), "K": ((3, 3), None), "T_world_cam": ((T, 4, 4), None)})
        for name, (shape, dtype) in expect.items():
            arr = getattr(self, name)
            if arr is None:
                continue
            if tuple(arr.shape) != shape:
                raise ValueError(f"{where}: camera {self.name!r} field {name!r} has shape "
                                 f"{tuple(arr.shape)}, expected {shape}")
            if dtype is not None and arr.dtype != dtype:
                raise ValueError(f"{where}: camera {self.name!r} field {name!r} has dtype "
                                 f"{arr.dtype}, expected {np.dtype(dtype)}")
        if self.depth_kind not in DEPTH_KINDS:
            raise ValueError(f"{where}: camera {self.name!r} depth_kind {self.depth_kind!r}, "
                             f"expected one of {DEPTH_KINDS}")


@dataclass
class Episode:
    """One episode of one source: several cameras over the same T time steps."""

    episode_id: str                    # unique within a dataset; letters, digits, '_' and '-' only
    source: str                        # the recipe's source name
    seed: int
    fps: float
    instruction: str
    embodiment: str
    cameras: list[CameraClip]
    state: np.ndarray | None = None    # [T,D] float32 robot state (joint positions, gripper, ...)
    state_names: list[str] = field(default_factory=list)
    action: np.ndarray | None = None   # [T,7] float32: ee position (3), ee axis-angle (3), gripper (1)
    ee_pose: np.ndarray | None = None  # [T,4,4] float64 world <- end effector
    keyframes: list[int] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)  # source-specific JSON-able metadata
    # Attempts that were generated but rejected before this one (e.g. a scripted expert that
    # failed its success predicate and was retried with the next derived seed): build summary.
    failed_attempts: int = 0

    @property
    def num_frames(self) -> int:
        return self.cameras[0].num_frames if self.cameras else 0

    def check(self) -> None:
        where = f"episode {self.episode_id!r}"
        if not self.cameras:
            raise ValueError(f"{where}: no cameras")
        T = self.num_frames
        for cam in self.cameras:
            cam.check(where)
            if cam.num_frames != T:
                raise ValueError(f"{where}: camera {cam.name!r} has {cam.num_frames} frames, "
                                 f"expected {T} like camera {self.cameras[0].name!r}")
        for name, width in (("state", None), ("action", 7)):
            arr = getattr(self, name)
            if arr is not None and (arr.ndim != 2 or arr.shape[0] != T or
                                    (width and arr.shape[1] != width)):
                raise ValueError(f"{where}: field {name!r} has shape {arr.shape}, expected "
                                 f"[{T},{width or 'D'}]")
        bad = [k for k in self.keyframes if not 0 <= k < T]
        if bad:
            raise ValueError(f"{where}: keyframes {bad} outside [0, {T})")
