"""Image sizes from file headers, so that a decompression bomb (a few hundred bytes claiming
20000x20000 pixels) is refused before OpenCV allocates the image. PNG, JPEG, BMP and WebP are
read here; other formats (TIFF) fall back to OpenCV's own pixel limit.
"""

from __future__ import annotations

import struct
from pathlib import Path

import cv2
import numpy as np

from .errors import InputError
from .limits import MAX_IMAGE_SIDE

_JPEG_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def image_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from the header, or None for a format not read here."""
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24:
        return struct.unpack(">II", data[16:24])
    if data[:2] == b"\xff\xd8":
        return _jpeg_size(data)
    if data[:2] == b"BM" and len(data) >= 26:
        w, h = struct.unpack("<ii", data[18:26])
        return abs(w), abs(h)
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return _webp_size(data)
    return None


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    i = 2
    while i + 9 < len(data):
        if data[i] != 0xFF:
            return None
        marker, length = data[i + 1], struct.unpack(">H", data[i + 2:i + 4])[0]
        if marker in _JPEG_SOF:
            h, w = struct.unpack(">HH", data[i + 5:i + 9])
            return w, h
        i += 2 + length
    return None


def _webp_size(data: bytes) -> tuple[int, int] | None:
    kind = data[12:16]
    if kind == b"VP8X" and len(data) >= 30:
        return 1 + int.from_bytes(data[24:27], "little"), 1 + int.from_bytes(data[27:30], "little")
    if kind == b"VP8 " and len(data) >= 30:
        w, h = struct.unpack("<HH", data[26:30])
        return w & 0x3FFF, h & 0x3FFF
    if kind == b"VP8L" and len(data) >= 25:
        bits = int.from_bytes(data[21:25], "little")
        return 1 + (bits & 0x3FFF), 1 + ((bits >> 14) & 0x3FFF)
    return None


def check_image_bytes(data: bytes, where: str, max_side: int = MAX_IMAGE_SIDE) -> None:
    size = image_size(data)
    if size is not None and max(size) > max_side:
        raise InputError(f"{where}: image header says {size[0]}x{size[1]} pixels, more than "
                         f"{max_side} a side")


def decode_image_bytes(data: bytes, flags: int, where: str) -> np.ndarray | None:
    """cv2.imdecode after the header check (None where OpenCV cannot decode, as imdecode)."""
    if not data:
        raise InputError(f"{where}: empty file (0 bytes), expected an image")
    check_image_bytes(data, where)
    try:
        return cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    except cv2.error as exc:     # OpenCV's own text is no error message
        raise InputError(f"{where}: not a readable image ({str(exc).strip().splitlines()[-1][:120]})") from None


def read_image(path: Path, flags: int, where: str) -> np.ndarray | None:
    """cv2.imread's result for `path`, after the header check."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise InputError(f"{where}: cannot read ({exc.strerror})") from exc
    return decode_image_bytes(data, flags, where)
