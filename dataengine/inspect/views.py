"""What the inspector shows, independent of where it came from (an Episode or stored samples).

A ClipView is one camera of one episode, channel-last numpy like an Episode's CameraClip; a
RobotView holds the episode-level series. Both an in-memory Episode (recipe preview) and a decoded
sample (`format.decode_sample`) are turned into these, so one logging path serves both.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..episode import Episode


@dataclass
class ClipView:
    episode_id: str
    camera: str
    fps: float
    rgb: np.ndarray                       # [T,H,W,3] uint8
    K: np.ndarray                         # [3,3]
    T_world_cam: np.ndarray               # [T,4,4] world <- camera (OpenCV axes)
    depth: np.ndarray | None = None       # [T,H,W] float32 (metres or relative, see depth_info)
    depth_valid: np.ndarray | None = None  # [T,H,W] bool (where 0 may be a real value)
    depth_info: dict[str, Any] = field(default_factory=lambda: {"kind": "metric"})
    normal: np.ndarray | None = None      # [T,H,W,3] camera frame
    flow: np.ndarray | None = None        # [T,H,W,2] pixels
    segmentation: np.ndarray | None = None  # [T,H,W] int
    labels: dict[int, str] = field(default_factory=dict)
    meta_text: str = ""                   # JSON metadata shown as a text document


@dataclass
class RobotView:
    episode_id: str
    fps: float
    instruction: str = ""
    embodiment: str = ""
    action: np.ndarray | None = None      # [T,7]
    state: np.ndarray | None = None       # [T,D]
    state_names: list[str] = field(default_factory=list)
    ee_pose: np.ndarray | None = None     # [T,4,4]


def views_from_episode(ep: Episode) -> tuple[RobotView, list[ClipView]]:
    robot = RobotView(ep.episode_id, ep.fps, ep.instruction, ep.embodiment, ep.action, ep.state,
                      list(ep.state_names), ep.ee_pose)
    clips = []
    for cam in ep.cameras:
        info = {"kind": cam.depth_kind, **_alignment(cam.provenance.get("depth", {}))}
        meta = {"episode_id": ep.episode_id, "camera": cam.name, "source": ep.source,
                "seed": ep.seed, "fps": ep.fps, "num_frames": cam.num_frames,
                "instruction": ep.instruction, "embodiment": ep.embodiment, "depth": info,
                "provenance": cam.provenance, "keyframes": ep.keyframes, "extra": ep.extra}
        valid = cam.valid if cam.depth_kind != "metric" else None
        clips.append(ClipView(ep.episode_id, cam.name, ep.fps, cam.rgb, cam.K, cam.T_world_cam,
                              cam.depth, valid, info, cam.normal, cam.flow, cam.segmentation,
                              dict(cam.segmentation_labels), _dump(meta)))
    return robot, clips


def views_from_sample(decoded: dict[str, Any]) -> tuple[RobotView, ClipView]:
    """Views of one decoded sample (`decode_sample` output: arrays + "meta")."""
    meta = decoded["meta"]
    arr = lambda name: None if name not in meta else np.asarray(meta[name], np.float32)  # noqa: E731
    fps = float(meta.get("fps", 1.0)) or 1.0
    robot = RobotView(meta["episode_id"], fps, meta.get("instruction", ""),
                      meta.get("embodiment", ""), arr("action"), arr("state"),
                      list(meta.get("state_names", [])),
                      None if "ee_pose" not in meta else np.asarray(meta["ee_pose"], np.float64))
    info = dict(meta.get("depth", {"kind": "metric"}))
    labels = {int(k): v for k, v in meta.get("segmentation", {}).get("labels", {}).items()}
    clip = ClipView(meta["episode_id"], meta["camera"], fps, decoded["rgb"],
                    np.asarray(meta["K"], np.float64), np.asarray(meta["T_world_cam"], np.float64),
                    decoded.get("depth"), decoded.get("depth_valid"), info, decoded.get("normal"),
                    decoded.get("flow"), decoded.get("segmentation"), labels, _dump(meta))
    return robot, clip


def _alignment(record: dict) -> dict:
    """Scale/shift an estimator stored with relative depth (see docs/inspect.md), if any."""
    return {k: float(record[k]) for k in ("scale", "shift") if k in record}


def _dump(meta: dict) -> str:
    # Robot series and poses are plotted elsewhere; the text view keeps the readable fields.
    skip = {"T_world_cam", "action", "state", "ee_pose"}
    return json.dumps({k: v for k, v in meta.items() if k not in skip}, indent=1, sort_keys=True,
                      default=str)
