"""`dataengine export DIR --to mcap OUT.mcap`: a Foxglove-viewable MCAP (foxglove-sdk protobuf schemas).

Per camera `<cam>`: `/<cam>/rgb` (foxglove.CompressedImage, PNG), `/<cam>/depth` (foxglove.RawImage,
32FC1 metres or relative units, 0 = invalid), `/<cam>/normal` (CompressedImage, the (n+1)/2 colour
map), `/<cam>/calibration` (foxglove.CameraCalibration). `/tf` (foxglove.FrameTransforms): world ->
`<cam>_optical` (OpenCV axes = ROS optical frame) and world -> `end_effector`. `/episode` and
`/action` are JSON. Episodes follow each other in time with a one-second gap.
"""

from __future__ import annotations

import json
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ..colour import normals_to_rgb, png_bytes
from ..errors import InputError
from .episodes import StoredEpisode, iter_episodes

WORLD = "world"
GAP_NS = 1_000_000_000
EPISODE_SCHEMA = {"type": "object", "properties": {
    "episode_id": {"type": "string"}, "instruction": {"type": "string"},
    "embodiment": {"type": "string"}, "cameras": {"type": "array", "items": {"type": "string"}},
    "meta": {"type": "string"}}}
ACTION_SCHEMA = {"type": "object", "properties": {
    "action": {"type": "array", "items": {"type": "number"}},
    "convention": {"type": "string"}}}


def _fox():
    try:
        import foxglove
        from foxglove import channels, messages
    except ImportError as exc:
        raise InputError("export --to mcap needs foxglove-sdk: pip install 'tesseract-dataengine[mcap]'") from exc
    return foxglove, channels, messages


class _Writer:
    """Channels are created on first use, all on one private foxglove Context."""

    def __init__(self, path: Path):
        self.fox, self.ch, self.m = _fox()
        self.ctx = self.fox.Context()
        self.mcap = self.fox.open_mcap(str(path), allow_overwrite=True, context=self.ctx)
        self.channels: dict[str, object] = {}
        self.messages = 0

    def channel(self, topic: str, kind: str | dict):
        if topic not in self.channels:
            self.channels[topic] = self.fox.Channel(topic, schema=kind, context=self.ctx) \
                if isinstance(kind, dict) else getattr(self.ch, kind)(topic, context=self.ctx)
        return self.channels[topic]

    def log(self, topic: str, kind, msg, t_ns: int) -> None:
        with _io_errors():
            self.channel(topic, kind).log(msg, log_time=t_ns)
        self.messages += 1

    def stamp(self, t_ns: int):
        return self.m.Timestamp(t_ns // 1_000_000_000, t_ns % 1_000_000_000)

    def close(self) -> None:
        with _io_errors():
            self.mcap.close()


@contextmanager
def _io_errors():
    """foxglove reports a failed write (full disk, ...) as RuntimeError("FoxgloveError: MCAP
    error: I/O error ..."): made an OSError, so export() reports it like any other write error."""
    try:
        yield
    except RuntimeError as exc:
        if "I/O error" not in str(exc):
            raise
        raise OSError(f"MCAP writer: {exc}") from exc


def export_mcap(source, out, episodes: int | None = None) -> str:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    w, t0, count = _Writer(out), 0, 0
    try:
        for ep in iter_episodes(source, episodes):
            t0 = _write_episode(w, ep, t0) + GAP_NS
            count += 1
    finally:
        w.close()
    return f"wrote {out}: {count} episodes, {w.messages} messages, {len(w.channels)} topics"


def _write_episode(w: _Writer, ep: StoredEpisode, t0: int) -> int:
    dt = 1e9 / ep.fps
    meta = ep.meta
    w.log("/episode", EPISODE_SCHEMA, {
        "episode_id": ep.episode_id, "instruction": meta.get("instruction", ""),
        "embodiment": meta.get("embodiment", ""), "cameras": ep.cameras,
        "meta": json.dumps({k: v for k, v in meta.items() if k not in ("T_world_cam", "action",
                                                                        "state", "ee_pose")})}, t0)
    action, ee = ep.series("action"), ep.series("ee_pose")
    t = t0
    for i in range(ep.num_frames):
        t = t0 + int(round(i * dt))
        transforms = []
        for s in ep.samples:
            transforms.append(_transform(w, s["meta"]["camera"] + "_optical",
                                         np.asarray(s["meta"]["T_world_cam"][i]), t))
            _write_camera_frame(w, s, i, t)
        if ee is not None:
            transforms.append(_transform(w, "end_effector", ee[i], t))
        w.log("/tf", "FrameTransformsChannel", w.m.FrameTransforms(transforms=transforms), t)
        if action is not None:
            w.log("/action", ACTION_SCHEMA, {"action": action[i].tolist(),
                                             "convention": meta.get("action_convention", "")}, t)
    return t


def _transform(w: _Writer, child: str, T: np.ndarray, t: int):
    """Pose of `child` in the world (maps child-frame points to the world, like T_world_cam)."""
    x, y, z, qw = Rotation.from_matrix(T[:3, :3]).as_quat()
    return w.m.FrameTransform(timestamp=w.stamp(t), parent_frame_id=WORLD, child_frame_id=child,
                              translation=w.m.Vector3(x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
                              rotation=w.m.Quaternion(x=float(x), y=float(y), z=float(z), w=float(qw)))


def _write_camera_frame(w: _Writer, s: dict, i: int, t: int) -> None:
    cam = s["meta"]["camera"]
    frame = cam + "_optical"
    H, W = s["rgb"].shape[1:3]
    stamp = w.stamp(t)
    w.log(f"/{cam}/rgb", "CompressedImageChannel",
          w.m.CompressedImage(timestamp=stamp, frame_id=frame, data=png_bytes(s["rgb"][i]), format="png"), t)
    if "depth" in s:
        d = np.ascontiguousarray(s["depth"][i], np.float32)
        w.log(f"/{cam}/depth", "RawImageChannel",
              w.m.RawImage(timestamp=stamp, frame_id=frame, width=W, height=H, encoding="32FC1",
                           step=4 * W, data=d.tobytes()), t)
    if "normal" in s:
        w.log(f"/{cam}/normal", "CompressedImageChannel",
              w.m.CompressedImage(timestamp=stamp, frame_id=frame,
                                  data=png_bytes(normals_to_rgb(s["normal"][i])), format="png"), t)
    K = np.asarray(s["meta"]["K"], np.float64)
    P = np.concatenate([K, np.zeros((3, 1))], axis=1)
    w.log(f"/{cam}/calibration", "CameraCalibrationChannel",
          w.m.CameraCalibration(timestamp=stamp, frame_id=frame, width=W, height=H,
                                distortion_model="plumb_bob", D=[0.0] * 5, K=K.ravel().tolist(),
                                R=np.eye(3).ravel().tolist(), P=P.ravel().tolist()), t)
