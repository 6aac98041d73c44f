"""Running per-feature statistics in LeRobot's stats.json shape (min, max, mean, std, count).

Vector features reduce over frames only (stats have the feature's shape, as LeRobot computes them);
image-like features (videos, depth, normals) reduce over frames and pixels, leaving one value per
channel with singleton pixel axes ([3,1,1] for videos, LeRobot's layout; [1,1] for depth,
[1,1,3] for normals), so the stats broadcast against a frame and stay small.
"""

from __future__ import annotations

import numpy as np


class RunningStats:
    def __init__(self, axes: tuple[int, ...]):
        self.axes = axes          # axes of a [N, ...] batch to reduce (0 = frames, always)
        self.n = 0
        self.sum = self.sumsq = self.min = self.max = None

    def add(self, batch: np.ndarray) -> None:
        x = batch.astype(np.float64)
        s, ss = x.sum(self.axes, keepdims=True)[0], (x * x).sum(self.axes, keepdims=True)[0]
        lo, hi = x.min(self.axes, keepdims=True)[0], x.max(self.axes, keepdims=True)[0]
        count = int(np.prod([x.shape[a] for a in self.axes]))
        if self.sum is None:
            self.sum, self.sumsq, self.min, self.max = s, ss, lo, hi
        else:
            self.sum, self.sumsq = self.sum + s, self.sumsq + ss
            self.min, self.max = np.minimum(self.min, lo), np.maximum(self.max, hi)
        self.n += count

    def frames(self, pixels_per_frame: int = 1) -> int:
        return self.n // pixels_per_frame

    def to_json(self, count: int) -> dict:
        mean = self.sum / self.n
        std = np.sqrt(np.maximum(self.sumsq / self.n - mean * mean, 0))
        return {"min": self.min.tolist(), "max": self.max.tolist(), "mean": mean.tolist(),
                "std": std.tolist(), "count": [int(count)]}


def video_stats() -> RunningStats:
    return RunningStats((0, 1, 2))  # [N,H,W,3] -> [1,1,3]; transposed to [3,1,1] on output


def video_stats_json(st: RunningStats, frames: int) -> dict:
    """Video stats in LeRobot's layout: channel-first [3,1,1], values scaled to [0,1]."""
    out = st.to_json(frames)
    return {k: (np.asarray(v) / 255.0).reshape(3, 1, 1).tolist() if k != "count" else v
            for k, v in out.items()}
