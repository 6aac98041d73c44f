"""Decoding a whole video file into RGB frames and timestamps, through PyAV or OpenCV.

Every failure is an InputError naming the file and, once decoding started, the frame: an empty
file, a file no demuxer opens, no video stream, a decode error part-way (truncated or corrupt
data), fewer frames than the container's header lists, or frames whose size changes mid-stream.

Memory is bounded before it is spent: a frame side over MAX_IMAGE_SIDE is refused from the stream
header, and decoding stops with an error once the frames would take more than MAX_DECODED_BYTES (a
few kB of H.264 can hold thousands of 4096x4096 frames of one colour).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..limits import MAX_IMAGE_SIDE

MAX_DECODED_BYTES = 4 << 30    # decoded RGB of one video (4 GiB: 4,660 frames of 640x480)


@dataclass
class DecodedVideo:
    frames: list[np.ndarray]     # [H,W,3] uint8 RGB each
    times: np.ndarray            # [T] seconds from the first frame
    fps: float                   # the stream's average rate
    backend: str


def decode_video(path: Path, backend: str = "auto", label: str | None = None) -> DecodedVideo:
    label = label or str(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise InputError(f"{label}: cannot read ({exc.strerror})") from exc
    if size == 0:
        raise InputError(f"{label}: empty file (0 bytes)")
    if backend == "auto":
        backend = "pyav" if _has_pyav() else "opencv"
    video = _decode_pyav(path, label) if backend == "pyav" else _decode_opencv(path, label)
    if not video.frames:
        raise InputError(f"{label}: no decodable frames ({video.backend})")
    return video


def _has_pyav() -> bool:
    try:
        import av  # noqa: F401
    except ImportError:
        return False
    return True


def _decode_pyav(path: Path, label: str) -> DecodedVideo:
    import av

    try:
        container = av.open(str(path))
    except (av.FFmpegError, OSError) as exc:
        raise InputError(f"{label}: cannot open as a video ({exc})") from exc
    with container:
        if not container.streams.video:
            raise InputError(f"{label}: has no video stream")
        stream = container.streams.video[0]
        _check_side(stream.codec_context.width, stream.codec_context.height, label)
        fps = float(stream.average_rate or stream.guessed_rate or 0) or 30.0
        frames, times = [], []
        try:
            for frame in container.decode(stream):
                rgb = frame.to_ndarray(format="rgb24")
                _check_size(frames, rgb, label)
                frames.append(rgb)
                times.append(frame.time if frame.time is not None else len(times) / fps)
        except av.FFmpegError as exc:
            raise InputError(f"{label}: decoding failed at frame {len(frames)} ({exc}); "
                             f"the file is truncated or corrupt") from exc
        listed = int(stream.frames or 0)
        if not listed and container.duration:  # matroska/webm list a duration, not a count
            listed = int(round(container.duration / 1e6 * fps))
    _check_count(len(frames), listed, label)
    return DecodedVideo(frames, _relative_times(times), fps, "pyav")


def _decode_opencv(path: Path, label: str) -> DecodedVideo:
    import cv2

    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise InputError(f"{label}: cannot open as a video (OpenCV)")
        _check_side(int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)), label)
        fps = float(cap.get(cv2.CAP_PROP_FPS)) or 30.0
        listed = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        frames, times = [], []
        while True:
            ok, bgr = cap.read()
            if not ok:
                break
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            _check_size(frames, rgb, label)
            frames.append(rgb)
            times.append(len(times) / fps)  # CAP_PROP_POS_MSEC is unreliable across containers
    finally:
        cap.release()
    _check_count(len(frames), listed, label)
    return DecodedVideo(frames, _relative_times(times), fps, "opencv")


def _check_side(width: int, height: int, label: str) -> None:
    if max(width, height) > MAX_IMAGE_SIDE:
        raise InputError(f"{label}: frames are {width}x{height}, more than {MAX_IMAGE_SIDE} pixels a side")


def _check_size(frames: list, rgb: np.ndarray, label: str) -> None:
    _check_side(rgb.shape[1], rgb.shape[0], label)
    if (len(frames) + 1) * rgb.nbytes > MAX_DECODED_BYTES:
        raise InputError(f"{label}: more than {len(frames)} frames of {rgb.shape[1]}x{rgb.shape[0]} "
                         f"({MAX_DECODED_BYTES >> 30} GiB decoded, the limit per video); cut the "
                         f"video into shorter clips")
    if frames and rgb.shape != frames[0].shape:
        raise InputError(f"{label}: frame {len(frames)} is {rgb.shape[1]}x{rgb.shape[0]}, "
                         f"frame 0 is {frames[0].shape[1]}x{frames[0].shape[0]} (mismatched sizes)")


def _check_count(decoded: int, listed: int, label: str) -> None:
    # Containers that list a frame count (mp4, avi) and deliver fewer frames were cut short.
    if listed > 0 and 0 < decoded < listed - 1:
        raise InputError(f"{label}: truncated: decoded {decoded} of the {listed} frames its header "
                         f"lists")


def _relative_times(times: list[float]) -> np.ndarray:
    t = np.asarray(times, np.float64)
    return t - t[0] if t.size else t
