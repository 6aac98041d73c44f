"""Reading one LeRobot v3 episode: its frame-table rows (pyarrow) and its frames (PyAV)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError


def frame_rows(root: Path, info: dict, ep_row: dict) -> dict[str, np.ndarray]:
    """Column -> [T, ...] numpy for the episode's rows of its data file."""
    import pyarrow.parquet as pq

    path = root / info["data_path"].format(chunk_index=ep_row["data/chunk_index"],
                                           file_index=ep_row["data/file_index"])
    table = pq.read_table(path)
    idx = np.asarray(table.column("index"))
    keep = np.flatnonzero((idx >= ep_row["dataset_from_index"]) & (idx < ep_row["dataset_to_index"]))
    if len(keep) != ep_row["length"]:
        raise InputError(f"{path}: episode {ep_row['episode_index']} has {len(keep)} rows, "
                         f"the episodes table says {ep_row['length']}")
    table = table.take(keep)
    return {name: _to_numpy(table.column(name)) for name in table.column_names}


def _to_numpy(col) -> np.ndarray | list:
    """Fixed-size and nested lists become dense arrays; structs (image bytes) stay Python."""
    import pyarrow as pa

    col = col.combine_chunks()
    shape = []
    while pa.types.is_fixed_size_list(col.type) or pa.types.is_list(col.type):
        if pa.types.is_fixed_size_list(col.type):
            shape.append(col.type.list_size)
        else:  # variable lists (e.g. written by HF datasets): every row must have the same length
            return np.asarray(col.to_pylist())
        col = col.flatten()
    if pa.types.is_struct(col.type) or pa.types.is_string(col.type):
        return col.to_pylist()
    return np.asarray(col).reshape(-1, *shape)


def read_frames(root: Path, info: dict, key: str, ep_row: dict, rows: dict) -> np.ndarray:
    """[T,H,W,3] uint8 frames of one camera for this episode."""
    if info["features"][key]["dtype"] == "image":
        import cv2

        imgs = [cv2.imdecode(np.frombuffer(x["bytes"], np.uint8), cv2.IMREAD_COLOR) for x in rows[key]]
        return np.stack([cv2.cvtColor(im, cv2.COLOR_BGR2RGB) for im in imgs])
    path = root / info["video_path"].format(video_key=key,
                                            chunk_index=ep_row[f"videos/{key}/chunk_index"],
                                            file_index=ep_row[f"videos/{key}/file_index"])
    start = float(ep_row[f"videos/{key}/from_timestamp"])
    frames = _decode_range(path, start, ep_row["length"], float(info["fps"]))
    if len(frames) != ep_row["length"]:
        raise InputError(f"{path}: episode {ep_row['episode_index']} has {len(frames)} frames "
                         f"from {start:.3f} s, expected {ep_row['length']}")
    return np.stack(frames)


def _decode_range(path: Path, start: float, count: int, fps: float) -> list[np.ndarray]:
    """`count` frames from `start` seconds: seek to the keyframe before, decode forward."""
    import av

    half = 0.5 / fps  # a frame belongs to the episode if its time is within half a frame
    out = []
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        container.seek(int(max(start - half, 0) / stream.time_base), stream=stream, backward=True)
        for frame in container.decode(stream):
            if frame.time is None or frame.time < start - half:
                continue
            out.append(frame.to_ndarray(format="rgb24"))
            if len(out) == count:
                break
    return out
