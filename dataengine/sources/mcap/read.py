"""Reading one episode's messages from an MCAP log and matching them to the colour frames."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from .index import EpisodeRef
from .ros_images import colour_frame, depth_frame


@dataclass
class LogClip:
    rgb: np.ndarray                  # [T,H,W,3] uint8
    depth: np.ndarray | None         # [T,H,W] float32 metres
    depth_encoding: str | None
    K: np.ndarray | None
    state: np.ndarray | None         # [T,D] joint positions
    state_names: list[str]
    instruction: str | None
    fps: float
    source_fps: float
    source_frames: int
    indices: np.ndarray


def read_episode(reader, topics, params, ref: EpisodeRef, label: str, select) -> LogClip:
    tol_ns = int(params.sync_tolerance_s * 1e9)
    start = None if ref.start_ns is None else ref.start_ns - tol_ns
    end = None if ref.end_ns is None else ref.end_ns + tol_ns + 1
    wanted = [t for t in (topics.color, topics.depth, topics.joint_states) if t]
    streams = _read(reader, wanted, start, end, label)
    colour = [(t, m) for t, m in streams[topics.color]
              if ref.start_ns is None or ref.start_ns <= t <= ref.end_ns]
    if not colour:
        raise InputError(f"{label}: topic {topics.color!r} has no messages")
    colour_ns = np.array([t for t, _ in colour], np.int64)
    times = (colour_ns - colour_ns[0]) / 1e9
    source_fps = float(1 / np.median(np.diff(times))) if len(times) > 1 else 1.0
    idx, fps = select(times, source_fps)
    rgb = _colour_frames(colour, idx, topics, label)
    depth, enc = _depth_frames(streams.get(topics.depth), colour_ns[idx], rgb.shape[1:3], topics,
                               params, label) if topics.depth else (None, None)
    state, names = _joint_states(streams.get(topics.joint_states), colour_ns[idx], tol_ns,
                                 topics.joint_states, label) if topics.joint_states else (None, [])
    K = _intrinsics(reader, topics.camera_info, rgb.shape[1:3], label) if topics.camera_info else None
    instruction = _instruction(reader, params.instruction_topic, colour_ns[0], ref, label)
    return LogClip(rgb, depth, enc, K, state, names, instruction, fps, source_fps, len(colour), idx)


def _read(reader, topics, start, end, label) -> dict[str, list]:
    out: dict[str, list] = {t: [] for t in topics}
    try:
        for _, channel, message, decoded in reader.iter_decoded_messages(
                topics=topics, starting_at=start, ending_before=end):
            out[channel.topic].append((message.log_time, decoded))
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - the mcap library raises many types for bad bytes
        raise InputError(f"{label}: reading {', '.join(topics)} failed, the log is truncated or "
                         f"corrupt ({type(exc).__name__}: {exc})") from exc
    return out


def _colour_frames(colour, idx, topics, label) -> np.ndarray:
    frames = []
    for i in idx:
        where = f"{label}: topic {topics.color!r} frame {int(i)}"
        f = colour_frame(topics.color_type, colour[i][1], where)
        if frames and f.shape != frames[0].shape:
            raise InputError(f"{where}: {f.shape[1]}x{f.shape[0]}, but frame {int(idx[0])} is "
                             f"{frames[0].shape[1]}x{frames[0].shape[0]} (mismatched frame sizes)")
        frames.append(f)
    return np.stack(frames)


def _nearest(times: np.ndarray, targets: np.ndarray) -> np.ndarray:
    j = np.clip(np.searchsorted(times, targets), 1, max(len(times) - 1, 1))
    left = np.maximum(j - 1, 0)
    return np.where(np.abs(times[left] - targets) <= np.abs(times[np.minimum(j, len(times) - 1)] - targets),
                    left, np.minimum(j, len(times) - 1))


def _depth_frames(depth_msgs, targets_ns, size, topics, params, label):
    tol_ns = int(params.sync_tolerance_s * 1e9)
    if not depth_msgs:
        raise InputError(f"{label}: depth topic {topics.depth!r} has no messages in this episode")
    times = np.array([t for t, _ in depth_msgs], np.int64)
    j = _nearest(times, targets_ns)
    frames = []
    for k, (jj, target) in enumerate(zip(j, targets_ns)):
        where = f"{label}: topic {topics.depth!r} frame {k}"
        if abs(int(times[jj]) - int(target)) > tol_ns:
            raise InputError(f"{where}: no depth message within {params.sync_tolerance_s} s of the "
                             f"colour frame")
        d = depth_frame(topics.depth_type, depth_msgs[jj][1], where, params.depth_scale_16u)
        if d.shape != tuple(size):
            raise InputError(f"{where}: depth is {d.shape[1]}x{d.shape[0]}, colour is "
                             f"{size[1]}x{size[0]} (mismatched frame sizes; is it registered?)")
        frames.append(d)
    msg = depth_msgs[0][1]
    enc = str(getattr(msg, "encoding", None) or getattr(msg, "format", ""))
    return np.stack(frames), enc


def _joint_states(msgs, targets_ns, tol_ns, topic, label):
    if not msgs:
        return None, []
    times = np.array([t for t, _ in msgs], np.int64)
    j = _nearest(times, targets_ns)
    names = list(msgs[j[0]][1].name)
    rows = []
    for k, jj in enumerate(j):
        msg = msgs[jj][1]
        if abs(int(times[jj]) - int(targets_ns[k])) > max(tol_ns, 1):
            raise InputError(f"{label}: topic {topic!r}: no joint state within tolerance of frame {k}")
        if list(msg.name) != names or len(msg.position) != len(names):
            raise InputError(f"{label}: topic {topic!r} frame {k}: joint names/positions change "
                             f"({list(msg.name)} vs {names})")
        rows.append(np.asarray(msg.position, np.float32))
    return np.stack(rows), names


def _intrinsics(reader, topic, size, label) -> np.ndarray:
    for _, _, _, msg in reader.iter_decoded_messages(topics=[topic]):
        K = np.asarray(msg.k, np.float64).reshape(3, 3)
        if msg.width and msg.height and (int(msg.height), int(msg.width)) != tuple(size):
            raise InputError(f"{label}: topic {topic!r} describes {msg.width}x{msg.height} images, "
                             f"colour is {size[1]}x{size[0]} (mismatched frame sizes)")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise InputError(f"{label}: topic {topic!r}: camera info has no focal length (k={msg.k})")
        return K
    raise InputError(f"{label}: camera info topic {topic!r} has no messages")


def _instruction(reader, topic, first_ns, ref, label) -> str | None:
    if not topic:
        return None
    before, during = None, None
    for _, _, message, msg in reader.iter_decoded_messages(topics=[topic]):
        text = str(getattr(msg, "data", "")).strip()
        if message.log_time <= first_ns:
            before = text
        elif during is None and (ref.end_ns is None or message.log_time <= ref.end_ns):
            during = text
    if before is None and during is None:
        raise InputError(f"{label}: instruction topic {topic!r} has no messages")
    return before if before is not None else during
