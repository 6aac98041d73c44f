"""RLBench-style keyframe discovery on the recorded frames.

RLBench (`keypoint_discovery` in C2F-ARM/PerAct) marks a frame as a keyframe when the gripper state
changes or the arm has come to a stop (all joint velocities near zero) after moving, always ending
with the last frame. We do the same on our frame-rate snapshots, with a small buffer so one pause
gives one keyframe.
"""

from __future__ import annotations

import numpy as np

STOP_VEL = 0.05      # rad/s: every arm joint slower than this counts as stopped
BUFFER = 4           # frames to wait after a keyframe before another pause can count


def discover(gripper: np.ndarray, velocities: np.ndarray) -> list[int]:
    """Keyframe indices from gripper states [T] and arm joint velocities [T,7]."""
    T = len(gripper)
    keys: list[int] = []
    since = BUFFER
    for t in range(1, T):
        changed = gripper[t] != gripper[t - 1]
        stopped = bool(np.all(np.abs(velocities[t]) < STOP_VEL))
        if changed or (stopped and since >= BUFFER and t < T - 1 and
                       gripper[t] == gripper[min(t + 1, T - 1)]):
            # a stop right after another stop is the same pause
            if changed or not (keys and keys[-1] == t - 1):
                keys.append(t)
                since = 0
                continue
        since += 1
    if not keys or keys[-1] != T - 1:
        keys.append(T - 1)
    return keys
