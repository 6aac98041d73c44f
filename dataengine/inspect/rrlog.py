"""Logging views to a rerun RecordingStream: `log_episode` and `log_sample` share everything below.

Images go in as encoded PNGs (rerun's EncodedImage / EncodedDepthImage) so recordings stay small;
segmentation ids go in raw (rerun has no encoded segmentation image) with class names as an
AnnotationContext. Time lines: `frame` (index) and `time` (seconds, index / fps).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import rerun as rr

from ..colour import flow_to_rgb, normals_to_rgb, png_bytes
from . import layout
from .depth import depth_png_meter, viewer_depth
from .points import MAX_POINTS, world_points
from .views import ClipView, RobotView, views_from_episode, views_from_sample


def log_episode(rec: rr.RecordingStream, episode, max_points: int = MAX_POINTS) -> None:
    """Log every camera of an in-memory Episode (e.g. a recipe preview) and its robot series."""
    robot, clips = views_from_episode(episode)
    log_robot(rec, robot)
    for clip in clips:
        log_clip(rec, clip, max_points)


def log_sample(rec: rr.RecordingStream, item: dict[str, Any], robot: bool = True,
               max_points: int = MAX_POINTS) -> None:
    """Log one decoded stored sample (`decode_sample` output); `robot=False` skips the episode-level
    series (already logged from another camera of the same episode)."""
    robot_view, clip = views_from_sample(item)
    if robot:
        log_robot(rec, robot_view)
    log_clip(rec, clip, max_points)


def _set_time(rec: rr.RecordingStream, i: int, fps: float) -> None:
    rec.set_time("frame", sequence=i)
    rec.set_time("time", duration=i / fps)


def _encoded(img: np.ndarray) -> rr.EncodedImage:
    return rr.EncodedImage(contents=png_bytes(img), media_type="image/png")


def log_robot(rec: rr.RecordingStream, robot: RobotView) -> None:
    ep = robot.episode_id
    rec.log(layout.world(ep), rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(layout.text(ep, "instruction"),
            rr.TextDocument(f"{robot.instruction}\n\nembodiment: {robot.embodiment}"), static=True)
    series = {"action": (robot.action, ["x", "y", "z", "rx", "ry", "rz", "gripper"]),
              "state": (robot.state, robot.state_names)}
    if robot.ee_pose is not None:
        pos = np.asarray(robot.ee_pose)[:, :3, 3]
        series["end_effector_position"] = (pos, ["x", "y", "z"])
        rec.log(layout.end_effector(ep) + "/path", rr.LineStrips3D([pos]), static=True)
    for name, (values, names) in series.items():
        if values is None:
            continue
        values = np.asarray(values, np.float64)
        names = list(names) if len(names) == values.shape[1] else [f"{name}[{j}]" for j in
                                                                    range(values.shape[1])]
        rec.log(layout.plot(ep, name), rr.SeriesLines(names=names), static=True)
        for i, row in enumerate(values):
            _set_time(rec, i, robot.fps)
            rec.log(layout.plot(ep, name), rr.Scalars(row))
            if name == "end_effector_position":
                rec.log(layout.end_effector(ep), rr.Points3D([row], radii=0.01))


def log_clip(rec: rr.RecordingStream, clip: ClipView, max_points: int = MAX_POINTS) -> None:
    ep, cam = clip.episode_id, clip.camera
    T, H, W = clip.rgb.shape[:3]
    rec.log(layout.image(ep, cam), rr.Pinhole(image_from_camera=clip.K, resolution=[W, H],
                                              camera_xyz=rr.ViewCoordinates.RDF), static=True)
    rec.log(layout.text(ep, f"meta/{cam}"),
            rr.TextDocument(f"```json\n{clip.meta_text}\n```", media_type=rr.MediaType.MARKDOWN),
            static=True)
    z = None
    if clip.depth is not None:
        z, how = viewer_depth(clip.depth, clip.depth_valid, clip.depth_info)
        rec.log(layout.text(ep, f"point_cloud/{cam}"), rr.TextDocument(how), static=True)
    if clip.segmentation is not None:
        rec.log(layout.image(ep, cam, "segmentation"),
                rr.AnnotationContext(sorted(clip.labels.items())), static=True)
    for i in range(T):
        _set_time(rec, i, clip.fps)
        _log_frame(rec, clip, i, z, max_points)


def _log_frame(rec, clip: ClipView, i: int, z: np.ndarray | None, max_points: int) -> None:
    ep, cam = clip.episode_id, clip.camera
    T_wc = np.asarray(clip.T_world_cam[i], np.float64)
    rec.log(layout.camera(ep, cam), rr.Transform3D(translation=T_wc[:3, 3], mat3x3=T_wc[:3, :3]))
    rec.log(layout.image(ep, cam, "rgb"), _encoded(clip.rgb[i]))
    if z is not None:
        rec.log(layout.image(ep, cam, "depth"), _depth_image(z[i]))
        pts, colours = world_points(z[i], clip.rgb[i], clip.K, T_wc, max_points)
        rec.log(layout.points(ep, cam), rr.Points3D(pts, colors=colours, radii=0.003))
    if clip.normal is not None:
        rec.log(layout.image(ep, cam, "normal"), _encoded(normals_to_rgb(clip.normal[i])))
    if clip.flow is not None:
        rec.log(layout.image(ep, cam, "flow"), _encoded(flow_to_rgb(clip.flow[i])))
    if clip.segmentation is not None:
        rec.log(layout.image(ep, cam, "segmentation"),
                rr.SegmentationImage(clip.segmentation[i].astype(np.uint16)))


def _depth_image(z: np.ndarray):
    """16-bit PNG depth (0.1 mm or 1 mm units) when it fits, else raw float32 metres."""
    meter = depth_png_meter(z)
    if meter is None:
        return rr.DepthImage(z, meter=1.0)
    q = np.round(z * meter).astype(np.uint16)
    return rr.EncodedDepthImage(png_bytes(q), media_type="image/png", meter=meter)
