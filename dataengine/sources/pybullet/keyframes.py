"""Keyframes: the expert's own waypoints (where each segment of its program ends), and the frames kept.

Keyframe 0 is the first frame; keyframe i >= 1 is the first recorded frame after the expert's i-th
waypoint was reached (the end of a straight move, of an arc's piece, of a gripper change; holds
extend the segment before them); the last keyframe is the last frame. The action stored at every
frame is the waypoint the segment in force ends at, so the action at keyframe i is waypoint i + 1:
what an executor drives to in order to get from keyframe i to keyframe i + 1 (`Runner.execute`).

`discover` is the older RLBench keypoint discovery (gripper changes and arm stops on the recorded
frames), kept as the baseline of benchmarks/keyframe_replay.py: it misses the motion between stops
(arcs, pours), which the waypoints carry.
"""

from __future__ import annotations

import numpy as np

STOP_VEL = 0.05      # rad/s: every arm joint slower than this counts as stopped
BUFFER = 4           # frames to wait after a keyframe before another pause can count


def waypoint_snapshots(snapshot_steps, waypoint_ends) -> list[int]:
    """Snapshot indices of the keyframes: 0, the first snapshot at or after each waypoint's end, the last."""
    steps = np.asarray(snapshot_steps)
    idx = np.searchsorted(steps, np.asarray(waypoint_ends, dtype=np.int64), side="left")
    idx = np.minimum(idx, len(steps) - 1)
    return sorted({0, len(steps) - 1, *(int(i) for i in idx)})


def snapshots_to_keep(n: int, keys: list[int], max_frames: int) -> list[int]:
    """At most `max_frames` of n snapshot indices, evenly spread, always keeping the keyframes `keys`.

    When the keyframes alone exceed max_frames, an evenly spaced subset of them (first and last
    included) is kept: the clip is then all keyframes, but not every waypoint has one.
    """
    if n <= max_frames:
        return list(range(n))
    keys = sorted(set(keys))
    if len(keys) >= max_frames:
        return [keys[int(i)] for i in np.unique(np.linspace(0, len(keys) - 1, max_frames).round())]
    chosen = list(keys)
    candidates = [int(c) for c in np.unique(np.linspace(0, n - 1, max_frames).round()) if c not in keys]
    while len(chosen) < max_frames and candidates:
        # the candidate farthest from every frame kept so far fills the largest gap
        far = max(candidates, key=lambda c: (min(abs(c - k) for k in chosen), -c))
        chosen.append(far)
        candidates.remove(far)
    return sorted(chosen)


def keyframe_positions(frames: list[int], key_snapshots: list[int]) -> list[int]:
    """Positions in the kept frames of the keyframe snapshots that were kept."""
    where = {s: i for i, s in enumerate(frames)}
    return sorted({where[s] for s in key_snapshots if s in where})


def discover(gripper: np.ndarray, velocities: np.ndarray) -> list[int]:
    """RLBench-style keyframe indices from gripper states [T] and arm joint velocities [T,7] (baseline)."""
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
