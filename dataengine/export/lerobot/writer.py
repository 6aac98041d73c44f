"""`dataengine export DIR --to lerobot OUT`: a LeRobot v3.0 dataset (layout: dataengine/lerobot_schema.py).

Every episode of the dataset becomes one LeRobot episode with all of its cameras; the task is the
instruction. RGB goes to one H.264 stream per camera, everything else (depth, normals, K, poses,
state, action) to the frame table as float32 arrays. What LeRobot cannot represent natively
(sample metadata, split, keyframes, segmentation labels) goes in `dataengine/*` columns of the
episodes table.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ... import lerobot_schema as S
from ...errors import InputError
from ...safe_paths import inside
from ..episodes import StoredEpisode, iter_episodes
from .stats import RunningStats, video_stats, video_stats_json
from .table import columns_for, meta_columns, tasks_table
from .video import CODEC, VideoStream


class LeRobotWriter:
    """Writes episodes as they come (frame table row group per episode), metadata at the end."""

    def __init__(self, root: Path, fps: int | None = None):
        self.root = root
        self.fps = fps          # None: the first episode's rate, which must then be an integer
        self.features: dict | None = None
        self.videos: dict[str, VideoStream] = {}
        self.table: pq.ParquetWriter | None = None
        self.stats: dict[str, RunningStats] = {}
        self.episodes: list[dict] = []
        self.tasks: dict[str, int] = {}
        self.frames = 0

    def add(self, ep: StoredEpisode) -> None:
        if self.fps is not None and abs(ep.fps - self.fps) > 1e-6:
            ep = ep.resampled(self.fps)   # LeRobot has one frame rate per dataset
        if self.features is None:
            self._start(ep)
        self._check(ep)
        task = self.tasks.setdefault(ep.meta.get("instruction", ""), len(self.tasks))
        cols = columns_for(ep, len(self.episodes), self.frames, task, self.features)
        for key, values in cols.items():
            if key in self.stats:
                self.stats[key].add(values)
        batch = pa.table({k: _arrow(v, self.features[k]) for k, v in cols.items()})
        if self.table is None:
            self.table = pq.ParquetWriter(self.root / S.data_path(), batch.schema, compression="zstd")
        self.table.write_table(batch)
        row = {"episode_index": len(self.episodes), "tasks": [ep.meta.get("instruction", "")],
               "length": ep.num_frames, "data/chunk_index": 0, "data/file_index": 0,
               "dataset_from_index": self.frames, "dataset_to_index": self.frames + ep.num_frames}
        for s in ep.samples:
            key = S.image_key(s["meta"]["camera"])
            start = self.videos[key].frames / self.fps
            self.videos[key].append(s["rgb"])
            self.stats[key].add(s["rgb"])
            row.update({f"videos/{key}/chunk_index": 0, f"videos/{key}/file_index": 0,
                        f"videos/{key}/from_timestamp": start,
                        f"videos/{key}/to_timestamp": self.videos[key].frames / self.fps})
        row.update({"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
                    **meta_columns(ep)})
        self.episodes.append(row)
        self.frames += ep.num_frames

    def _start(self, ep: StoredEpisode) -> None:
        (self.root / S.data_path()).parent.mkdir(parents=True, exist_ok=True)
        if self.fps is None:
            if abs(round(ep.fps) - ep.fps) > 1e-6:
                raise InputError(f"export --to lerobot: LeRobot v3 needs one integer fps; episode "
                                 f"{ep.episode_id!r} has {ep.fps:.4g}: pass --fps N to resample")
            self.fps = int(round(ep.fps))
        self.cameras = ep.cameras
        self.features = dict(S.DEFAULT_FEATURES)
        for s in ep.samples:
            cam, (H, W) = s["meta"]["camera"], s["rgb"].shape[1:3]
            # Camera names come from the data: checked in iter_episodes, and the path again here.
            video = VideoStream(inside(self.root, S.video_path(S.image_key(cam))), self.fps, H, W)
            self.videos[S.image_key(cam)] = video
            self.features[S.image_key(cam)] = S.video_feature(H, W, self.fps, CODEC, video.pix_fmt)
            self.stats[S.image_key(cam)] = video_stats()
            if "depth" in s:
                self.features[S.depth_key(cam)] = S.array_feature([H, W], ["height", "width"])
                self.stats[S.depth_key(cam)] = RunningStats((0, 1, 2))
            if "normal" in s:
                self.features[S.normal_key(cam)] = S.array_feature([H, W, 3], ["height", "width", "xyz"])
                self.stats[S.normal_key(cam)] = RunningStats((0, 1, 2))
            self.features[S.K_key(cam)] = S.array_feature([3, 3])
            self.features[S.pose_key(cam)] = S.array_feature([4, 4])
        for name, key, names in (("state", "observation.state", ep.meta.get("state_names")),
                                 ("action", "action", S.ACTION_NAMES)):
            values = ep.series(name)
            if values is not None:
                self.features[key] = S.array_feature([values.shape[1]], names or None)
                self.stats[key] = RunningStats((0,))
        if ep.series("ee_pose") is not None:
            self.features["observation.ee_pose"] = S.array_feature([4, 4])
        for key in S.DEFAULT_FEATURES:
            self.stats[key] = RunningStats((0,))

    def _check(self, ep: StoredEpisode) -> None:
        if ep.cameras != self.cameras:
            raise InputError(f"export --to lerobot: episode {ep.episode_id!r} has cameras "
                             f"{ep.cameras}, the first episode had {self.cameras}")
        for s in ep.samples:
            want = self.features[S.image_key(s["meta"]["camera"])]["shape"][:2]
            if list(s["rgb"].shape[1:3]) != want:
                raise InputError(f"export --to lerobot: episode {ep.episode_id!r} camera "
                                 f"{s['meta']['camera']!r} is {s['rgb'].shape[1:3]}, expected {want}")

    def finish(self, splits: dict[str, str]) -> None:
        if self.features is None:
            raise InputError("export --to lerobot: the dataset has no samples")
        self.table.close()
        for v in self.videos.values():
            v.close()
        _write_json(self.root / S.STATS_PATH, self._stats_json())
        pq.write_table(tasks_table(self.tasks), self.root / S.TASKS_PATH)
        path = self.root / S.episodes_path()
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(self.episodes), path)
        _write_json(self.root / S.INFO_PATH, self._info(splits))

    def _stats_json(self) -> dict:
        out = {}
        for key, st in self.stats.items():
            out[key] = video_stats_json(st, self.frames) if self.features[key]["dtype"] == "video" \
                else st.to_json(self.frames)
        return out

    def _info(self, splits: dict[str, str]) -> dict:
        first = self.episodes[0]
        return {"codebase_version": S.CODEBASE_VERSION, "robot_type": first.get("dataengine/embodiment"),
                "total_episodes": len(self.episodes), "total_frames": self.frames,
                "total_tasks": len(self.tasks), "chunks_size": S.CHUNKS_SIZE,
                "data_files_size_in_mb": S.DATA_FILES_SIZE_MB,
                "video_files_size_in_mb": S.VIDEO_FILES_SIZE_MB, "fps": self.fps, "splits": splits,
                "data_path": S.DATA_PATH, "video_path": S.VIDEO_PATH, "features": self.features,
                "dataengine": {"conventions": "docs/format.md; features: docs/interchange.md"}}


def _arrow(values: np.ndarray, feature: dict) -> pa.Array:
    """Numpy [N, *shape] -> nested fixed-size lists (scalars for shape [1])."""
    dtype = pa.from_numpy_dtype(np.dtype(feature["dtype"]))
    shape = feature["shape"]
    if list(shape) == [1]:
        return pa.array(np.asarray(values).reshape(-1), type=dtype)
    arr = pa.array(np.ascontiguousarray(values, dtype=feature["dtype"]).reshape(-1), type=dtype)
    for size in reversed(shape):
        arr = pa.FixedSizeListArray.from_arrays(arr, size)
    return arr


def _write_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2))


def _splits(rows: list[dict]) -> dict[str, str]:
    """LeRobot's "splits" ({"train": "0:40", ...}) when each split is one contiguous range."""
    out: dict[str, list[int]] = {}
    for i, row in enumerate(rows):
        out.setdefault(row["dataengine/split"], []).append(i)
    if all(idx == list(range(idx[0], idx[-1] + 1)) for idx in out.values()):
        return {k: f"{v[0]}:{v[-1] + 1}" for k, v in out.items()}
    return {"train": f"0:{len(rows)}"}  # interleaved: per-episode split is in dataengine/split


def export_lerobot(source, out, episodes: int | None = None,
                   modalities: list[str] | None = None, fps: int | None = None) -> str:
    """`modalities` (e.g. ["rgb", "depth"]) leaves the other image-like modalities out; `fps`
    resamples every episode to that rate (nearest frame)."""
    writer = LeRobotWriter(Path(out), fps)
    for ep in iter_episodes(source, episodes):
        if modalities is not None:
            drop = {"depth", "normal"} - set(modalities)
            ep.samples = [{k: v for k, v in s.items() if k not in drop} for s in ep.samples]
        writer.add(ep)
    writer.finish(_splits(writer.episodes))
    return (f"wrote {out}: LeRobot {S.CODEBASE_VERSION}, {len(writer.episodes)} episodes, "
            f"{writer.frames} frames, {len(writer.videos)} video streams")
