"""Colour images of geometric modalities, for viewing only (never stored)."""

from __future__ import annotations

import cv2
import numpy as np


def normals_to_rgb(normal: np.ndarray) -> np.ndarray:
    """[...,3] camera-frame unit normals -> uint8 colour, the usual (n + 1) / 2 map.

    Zero (invalid) normals come out mid-grey. OpenCV axes: +x right is red, +y down is green, and a
    normal facing the camera (-z) is dark in blue.
    """
    return np.clip((normal + 1.0) * 127.5, 0, 255).astype(np.uint8)


def flow_to_rgb(flow: np.ndarray, max_magnitude: float | None = None) -> np.ndarray:
    """[H,W,2] flow in pixels -> uint8 RGB on the standard colour wheel.

    Hue = direction, saturation = magnitude relative to `max_magnitude` (default: the frame's
    largest), white = no motion (the Middlebury/Baker et al. convention viewers expect).
    """
    fx, fy = flow[..., 0].astype(np.float32), flow[..., 1].astype(np.float32)
    mag, ang = cv2.cartToPolar(fx, fy, angleInDegrees=True)
    scale = float(max_magnitude if max_magnitude else mag.max())
    sat = np.clip(mag / scale, 0, 1) if scale > 0 else np.zeros_like(mag)
    hsv = np.stack([ang / 2.0, sat * 255.0, np.full_like(mag, 255.0)], axis=-1).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


def png_bytes(img: np.ndarray) -> bytes:
    """One RGB ([H,W,3]) or single-channel 8/16-bit image as PNG bytes (zlib level 1: fast)."""
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(img), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise ValueError(f"PNG encoding failed for an image of shape {img.shape}")
    return buf.tobytes()
