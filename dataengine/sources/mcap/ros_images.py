"""ROS 2 image messages (decoded by mcap-ros2-support) to numpy: sensor_msgs/Image and
CompressedImage, colour and depth. No ROS install is needed.

Colour: rgb8, bgr8, rgba8, bgra8, mono8, mono16 (Image); jpeg/png (CompressedImage). Depth, in
metres: 16UC1 / mono16 in millimetres (scaled by `scale_16u`), 32FC1 in metres (Image), and
compressed_depth_image_transport's "compressedDepth" PNG (16UC1 raw, 32FC1 inverse-quantised).
Everything else is an InputError naming the file, topic, frame and encoding.
"""

from __future__ import annotations

import struct

import cv2
import numpy as np

from ...errors import InputError
from ...image_header import decode_image_bytes

COLOUR_ENCODINGS = {"rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "rgba8": (np.uint8, 4),
                    "bgra8": (np.uint8, 4), "mono8": (np.uint8, 1), "8uc3": (np.uint8, 3)}
DEPTH_ENCODINGS = {"16uc1": (np.uint16, 1), "mono16": (np.uint16, 1), "32fc1": (np.float32, 1)}


def is_depth_encoding(encoding: str) -> bool:
    return encoding.lower() in DEPTH_ENCODINGS


def is_compressed_depth(fmt: str) -> bool:
    return "compresseddepth" in fmt.lower().replace(" ", "")


def _raw_pixels(msg, table, where) -> np.ndarray:
    enc = str(msg.encoding).lower()
    if enc not in table:
        raise InputError(f"{where}: unknown image encoding {msg.encoding!r}; supported: "
                         f"{', '.join(sorted(table))}")
    dtype, channels = table[enc]
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    H, W, step = int(msg.height), int(msg.width), int(msg.step)
    row_bytes = W * channels * dt.itemsize
    data = bytes(msg.data)
    if step < row_bytes or len(data) < step * H:
        raise InputError(f"{where}: {len(data)} data bytes with step {step} do not hold a "
                         f"{W}x{H} {msg.encoding} image")
    rows = np.frombuffer(data, np.uint8, count=step * H).reshape(H, step)[:, :row_bytes]
    arr = np.ascontiguousarray(rows).view(dt).reshape(H, W, channels)
    return arr.astype(dt.newbyteorder("="))


def colour_from_image(msg, where: str) -> np.ndarray:
    """[H,W,3] uint8 RGB from a sensor_msgs/Image."""
    arr = _raw_pixels(msg, {**COLOUR_ENCODINGS, "mono16": (np.uint16, 1)}, where)
    enc = str(msg.encoding).lower()
    if enc == "mono16":
        arr = (arr >> 8).astype(np.uint8)
    if arr.shape[2] == 1:
        return np.repeat(arr, 3, axis=2)
    if enc.startswith("bgr"):
        arr = arr[..., 2::-1]
    return np.ascontiguousarray(arr[..., :3])


def colour_from_compressed(msg, where: str) -> np.ndarray:
    img = decode_image_bytes(bytes(msg.data), cv2.IMREAD_COLOR, where)
    if img is None:
        raise InputError(f"{where}: CompressedImage (format {msg.format!r}) does not decode")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def depth_from_image(msg, where: str, scale_16u: float) -> np.ndarray:
    """[H,W] float32 metres (0 = invalid) from a depth sensor_msgs/Image."""
    arr = _raw_pixels(msg, DEPTH_ENCODINGS, where)[..., 0]
    if arr.dtype == np.uint16:
        return arr.astype(np.float32) * np.float32(scale_16u)
    return np.where(np.isfinite(arr) & (arr > 0), arr, 0).astype(np.float32)


def depth_from_compressed(msg, where: str, scale_16u: float) -> np.ndarray:
    """compressed_depth_image_transport: a 12-byte header (format, depthQuantA, depthQuantB) + PNG."""
    data = bytes(msg.data)
    if not is_compressed_depth(str(msg.format)) or len(data) <= 12:
        raise InputError(f"{where}: CompressedImage format {msg.format!r} is not compressedDepth")
    _, quant_a, quant_b = struct.unpack("<iff", data[:12])
    img = decode_image_bytes(data[12:], cv2.IMREAD_UNCHANGED, where)
    if img is None or img.ndim != 2 or img.dtype != np.uint16:
        raise InputError(f"{where}: compressedDepth payload is not a 16-bit single-channel PNG")
    if str(msg.format).lower().startswith("32fc1"):
        q = img.astype(np.float32)
        with np.errstate(divide="ignore"):
            depth = np.where(q > 0, quant_a / (q - quant_b), 0)
        return np.where(np.isfinite(depth) & (depth > 0), depth, 0).astype(np.float32)
    return img.astype(np.float32) * np.float32(scale_16u)


def colour_frame(schema: str, msg, where: str) -> np.ndarray:
    return colour_from_compressed(msg, where) if schema == "CompressedImage" else \
        colour_from_image(msg, where)


def depth_frame(schema: str, msg, where: str, scale_16u: float) -> np.ndarray:
    return depth_from_compressed(msg, where, scale_16u) if schema == "CompressedImage" else \
        depth_from_image(msg, where, scale_16u)
