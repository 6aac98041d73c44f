"""One H.264 stream per camera with every episode back to back (LeRobot v3 concatenates episodes;
the episodes table records each one's from/to timestamps)."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np

CODEC = "h264"


class VideoStream:
    """Frames appended episode after episode; pts = global frame index in a 1/fps time base, so
    every frame sits exactly at index / fps seconds (LeRobot looks frames up by timestamp)."""

    def __init__(self, path: Path, fps: int, H: int, W: int, crf: int = 18):
        import av

        path.parent.mkdir(parents=True, exist_ok=True)
        self.pix_fmt = "yuv420p" if H % 2 == 0 and W % 2 == 0 else "yuv444p"
        self.container = av.open(str(path), mode="w")
        self.stream = self.container.add_stream("libx264", rate=Fraction(fps))
        self.stream.width, self.stream.height, self.stream.pix_fmt = W, H, self.pix_fmt
        self.stream.time_base = Fraction(1, fps)
        # Short GOP, no B-frames: random access to any frame decodes at most one other frame.
        self.stream.options = {"crf": str(crf), "g": "2", "bf": "0", "preset": "fast"}
        self.frames = 0

    def append(self, rgb: np.ndarray) -> None:
        import av

        for img in rgb:
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="rgb24")
            frame.pts = self.frames
            self.container.mux(self.stream.encode(frame))
            self.frames += 1

    def close(self) -> None:
        self.container.mux(self.stream.encode(None))
        self.container.close()
