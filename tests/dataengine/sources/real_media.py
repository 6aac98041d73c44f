"""Real media files for the tests: videos written with PyAV and OpenCV, frame folders, and
(see mcap_media.py) MCAP logs. Frames show a smooth random texture sliding by a known shift per
frame, so optical flow has a known answer."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

H, W = 32, 48


def texture(seed: int = 0, height: int = H + 16, width: int = W + 32) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = rng.uniform(0, 255, (height, width, 3)).astype(np.float32)
    return cv2.GaussianBlur(noise, (0, 0), 1.5).clip(0, 255)


def sliding_frames(n: int = 8, shift=(1, 0), seed: int = 0, height: int = H, width: int = W
                   ) -> np.ndarray:
    """[n,H,W,3] uint8: frame t is a window onto the texture moved by t*shift (dx, dy) pixels, so
    the content moves by -shift per frame (true forward flow: (-dx, -dy) everywhere)."""
    tex = texture(seed, height + 16, width + 32)
    tex = (tex - tex.min()) / (np.ptp(tex) + 1e-6) * 255
    out = []
    for t in range(n):
        x0, y0 = 4 + t * shift[0], 4 + t * shift[1]
        out.append(tex[y0:y0 + height, x0:x0 + width])
    return np.stack(out).astype(np.uint8)


def write_video_pyav(path: Path, frames: np.ndarray, fps: int = 10, codec: str = "libx264") -> Path:
    import av

    with av.open(str(path), "w") as c:
        s = c.add_stream(codec, rate=fps)
        s.width, s.height = frames.shape[2], frames.shape[1]
        s.pix_fmt = "yuv420p"
        if codec == "libx264":
            s.options = {"crf": "0"}   # near-lossless so decoded frames match the written ones
        for f in frames:
            for pkt in s.encode(av.VideoFrame.from_ndarray(f, format="rgb24")):
                c.mux(pkt)
        for pkt in s.encode():
            c.mux(pkt)
    return path


def write_video_opencv(path: Path, frames: np.ndarray, fps: int = 10, fourcc: str = "MJPG") -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps,
                             (frames.shape[2], frames.shape[1]))
    assert writer.isOpened(), f"OpenCV cannot write {path}"
    for f in frames:
        writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    writer.release()
    return path


def write_frame_folder(folder: Path, frames: np.ndarray, depth_mm: np.ndarray | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for t, f in enumerate(frames):
        cv2.imwrite(str(folder / f"frame_{t}.png"), cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
        if depth_mm is not None:
            (folder / "depth").mkdir(exist_ok=True)
            cv2.imwrite(str(folder / "depth" / f"frame_{t}.png"), depth_mm[t].astype(np.uint16))
    return folder


def plane_depth_mm(n: int, height: int = H, width: int = W) -> np.ndarray:
    """A tilted plane 0.8-1.2 m away, in millimetres (uint16), the same for every frame."""
    v = np.linspace(800, 1200, height)[:, None] * np.ones((1, width))
    return np.tile(v[None], (n, 1, 1)).astype(np.uint16)
