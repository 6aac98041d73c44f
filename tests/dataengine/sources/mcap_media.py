"""Real MCAP robot logs for the tests, written with mcap-ros2-support and the ROS 2 message
definitions (no ROS install): colour (Image rgb8/bgr8 or CompressedImage jpeg/png), depth
(16UC1 mm or 32FC1 m, Image or compressedDepth), CameraInfo, JointState and std_msgs/String."""

from __future__ import annotations

import struct
from pathlib import Path

import cv2
import numpy as np
from mcap_ros2.writer import Writer

SEP = "=" * 80
TIME = "int32 sec\nuint32 nanosec"
HEADER = "builtin_interfaces/Time stamp\nstring frame_id"
DEPS = f"{SEP}\nMSG: std_msgs/Header\n{HEADER}\n{SEP}\nMSG: builtin_interfaces/Time\n{TIME}\n"
MSGDEFS = {
    "sensor_msgs/msg/Image": "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
                             "uint8 is_bigendian\nuint32 step\nuint8[] data\n" + DEPS,
    "sensor_msgs/msg/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data\n" + DEPS,
    "sensor_msgs/msg/CameraInfo": (
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n"
        "float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\n"
        "sensor_msgs/RegionOfInterest roi\n" + DEPS +
        f"{SEP}\nMSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\n"
        "uint32 height\nuint32 width\nbool do_rectify\n"),
    "sensor_msgs/msg/JointState": "std_msgs/Header header\nstring[] name\nfloat64[] position\n"
                                  "float64[] velocity\nfloat64[] effort\n" + DEPS,
    "std_msgs/msg/String": "string data\n",
}
K_TEST = [[40.0, 0, 23.5], [0, 40.0, 15.5], [0, 0, 1]]


class LogWriter:
    """Thin helper: `LogWriter(path)` then `image(...)`, `depth(...)`, ... with times in seconds."""

    def __init__(self, path: Path):
        self.f = open(path, "wb")
        self.w = Writer(self.f)
        self.schemas = {name: self.w.register_msgdef(name, text) for name, text in MSGDEFS.items()}

    def _write(self, topic, type_name, msg, t):
        ns = int(round(t * 1e9))
        self.w.write_message(topic, self.schemas[type_name], msg, log_time=ns, publish_time=ns)

    @staticmethod
    def _header(t):
        return {"stamp": {"sec": int(t), "nanosec": int(round((t % 1) * 1e9))}, "frame_id": "cam"}

    def image(self, topic, t, arr: np.ndarray, encoding: str, bigendian: bool = False, pad: int = 0):
        H, W = arr.shape[:2]
        if bigendian:
            arr = arr.astype(arr.dtype.newbyteorder(">"))
        rows = arr.reshape(H, -1).view(np.uint8)
        step = rows.shape[1] + pad   # row padding exercises `step`
        data = np.zeros((H, step), np.uint8)
        data[:, :rows.shape[1]] = rows
        self._write(topic, "sensor_msgs/msg/Image", {
            "header": self._header(t), "height": H, "width": W, "encoding": encoding,
            "is_bigendian": int(bigendian), "step": step, "data": data.tobytes()}, t)

    def compressed(self, topic, t, rgb: np.ndarray, fmt: str = "jpeg"):
        ok, buf = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        assert ok
        self._write(topic, "sensor_msgs/msg/CompressedImage",
                    {"header": self._header(t), "format": fmt, "data": buf.tobytes()}, t)

    def compressed_depth(self, topic, t, depth_mm: np.ndarray):
        ok, buf = cv2.imencode(".png", depth_mm.astype(np.uint16))
        header = struct.pack("<iff", 0, 0.0, 0.0)   # compressed_depth_image_transport ConfigHeader
        self._write(topic, "sensor_msgs/msg/CompressedImage", {
            "header": self._header(t), "format": "16UC1; compressedDepth png",
            "data": header + buf.tobytes()}, t)

    def camera_info(self, topic, t, H, W, K=K_TEST):
        k = [float(x) for row in K for x in row]
        self._write(topic, "sensor_msgs/msg/CameraInfo", {
            "header": self._header(t), "height": H, "width": W, "distortion_model": "plumb_bob",
            "d": [0.0] * 5, "k": k, "r": [1.0, 0, 0, 0, 1, 0, 0, 0, 1],
            "p": k[:3] + [0.0] + k[3:6] + [0.0] + k[6:] + [0.0], "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}}, t)

    def joints(self, topic, t, names, positions):
        self._write(topic, "sensor_msgs/msg/JointState", {
            "header": self._header(t), "name": list(names), "position": [float(p) for p in positions],
            "velocity": [], "effort": []}, t)

    def string(self, topic, t, text):
        self._write(topic, "std_msgs/msg/String", {"data": text}, t)

    def close(self):
        self.w.finish()
        self.f.close()


def write_robot_log(path: Path, frames: np.ndarray, depth_mm: np.ndarray, times, *,
                    colour="raw", depth="16UC1", instruction: str | None = "pick up the cube",
                    markers=(), joint_names=("j1", "j2")) -> Path:
    """A log like a real robot's: colour + aligned depth + camera info + joint states per frame."""
    log = LogWriter(path)
    H, W = frames.shape[1:3]
    if instruction is not None:
        log.string("/task/instruction", times[0] - 0.01, instruction)
    for t_marker, text in markers:
        log.string("/episode_marker", t_marker, text)
    for i, t in enumerate(times):
        if colour == "raw":
            log.image("/camera/color/image_raw", t, frames[i], "rgb8", pad=4)
        elif colour == "bgr8":
            log.image("/camera/color/image_raw", t, frames[i][..., ::-1].copy(), "bgr8")
        else:
            log.compressed("/camera/color/image_raw/compressed", t, frames[i], colour)
        if depth == "16UC1":
            log.image("/camera/aligned_depth_to_color/image_raw", t + 0.002, depth_mm[i], "16UC1")
        elif depth == "32FC1":
            log.image("/camera/aligned_depth_to_color/image_raw", t + 0.002,
                      depth_mm[i].astype(np.float32) / 1000, "32FC1", bigendian=True)
        elif depth == "compressed":
            log.compressed_depth("/camera/aligned_depth_to_color/image_raw/compressedDepth",
                                 t + 0.002, depth_mm[i])
        log.camera_info("/camera/color/camera_info", t, H, W)
        log.joints("/joint_states", t + 0.001, joint_names, [0.1 * i, -0.2 * i])
    log.close()
    return path
