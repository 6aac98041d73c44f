"""Rows of the LeRobot frame table and episodes table for one stored episode."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa

from ... import lerobot_schema as S
from ..episodes import StoredEpisode

BIG = ("T_world_cam", "action", "state", "ee_pose")  # carried as features, not in the JSON


def columns_for(ep: StoredEpisode, episode_index: int, first_index: int, task: int,
                features: dict) -> dict[str, np.ndarray]:
    """Feature key -> [T, *shape] array for every non-video feature of this episode."""
    T = ep.num_frames
    cols = {"timestamp": (np.arange(T) / ep.fps).astype(np.float32),
            "frame_index": np.arange(T, dtype=np.int64),
            "episode_index": np.full(T, episode_index, np.int64),
            "index": np.arange(first_index, first_index + T, dtype=np.int64),
            "task_index": np.full(T, task, np.int64)}
    for s in ep.samples:
        cam = s["meta"]["camera"]
        if S.depth_key(cam) in features:
            cols[S.depth_key(cam)] = s["depth"]
        if S.normal_key(cam) in features:
            cols[S.normal_key(cam)] = s["normal"]
        cols[S.K_key(cam)] = np.broadcast_to(np.asarray(s["meta"]["K"], np.float32), (T, 3, 3))
        cols[S.pose_key(cam)] = np.asarray(s["meta"]["T_world_cam"], np.float32)
    for name, key in (("state", "observation.state"), ("action", "action"),
                      ("ee_pose", "observation.ee_pose")):
        if key in features:
            values = ep.series(name)
            if values is None:
                raise ValueError(f"episode {ep.episode_id!r} lacks {name}, which the first had")
            cols[key] = values.astype(np.float32)
    return cols


def meta_columns(ep: StoredEpisode) -> dict:
    """`dataengine/*` columns of the episodes table: what LeRobot has no feature for."""
    metas = {s["meta"]["camera"]: {k: v for k, v in s["meta"].items() if k not in BIG}
             for s in ep.samples}
    return {"dataengine/episode_id": ep.episode_id, "dataengine/split": ep.meta.get("split", ""),
            "dataengine/embodiment": ep.meta.get("embodiment", ""),
            "dataengine/keyframes": [int(k) for k in ep.meta.get("keyframes", [])],
            "dataengine/meta": json.dumps(metas, sort_keys=True)}


def tasks_table(tasks: dict[str, int]) -> pa.Table:
    """meta/tasks.parquet as pandas writes a DataFrame indexed by task (LeRobot reads it with
    pandas and looks tasks up by that index), without needing pandas here."""
    names = sorted(tasks, key=tasks.get)
    table = pa.table({"task_index": pa.array([tasks[n] for n in names], pa.int64()),
                      "task": pa.array(names, pa.string())})
    pandas_meta = {"index_columns": ["task"], "column_indexes": [
        {"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object",
         "metadata": {"encoding": "UTF-8"}}],
        "columns": [{"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
                     "numpy_type": "int64", "metadata": None},
                    {"name": "task", "field_name": "task", "pandas_type": "unicode",
                     "numpy_type": "object", "metadata": None}],
        "creator": {"library": "pyarrow", "version": pa.__version__}, "pandas_version": "2.2.3"}
    return table.replace_schema_metadata({"pandas": json.dumps(pandas_meta)})
