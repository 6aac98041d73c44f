"""A source that reads a local LeRobot v3.0 dataset folder as episodes (layout: dataengine/lerobot_schema.py).

Use it to annotate an existing LeRobot dataset with depth, normals and flow: each LeRobot episode
becomes one Episode with one CameraClip per video (or image) feature. What the folder carries is
used as is: our own exports bring depth, normals, K and poses back exactly; for other datasets K
comes from `fov_deg` (a guess, recorded in provenance) and the camera pose is the identity.
Videos are decoded with PyAV; tables are read with pyarrow.
"""

from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path

import numpy as np
from pydantic import Field

from .. import geometry
from .. import lerobot_schema as S
from ..episode import CameraClip, Episode
from ..errors import InputError
from .base import SourceParams
from .lerobot_read import frame_rows, read_frames


class LeRobotSource:
    class Params(SourceParams):
        root: str = Field(description="local LeRobot v3.0 dataset folder (with meta/info.json)")
        cameras: list[str] | None = Field(None, description="camera names (default: every video)")
        fov_deg: float = Field(60.0, gt=1, lt=170, description="vertical FOV when K is not stored")
        embodiment: str | None = Field(None, description="default: info.json robot_type")

    def __init__(self, params: "LeRobotSource.Params", name: str):
        self.params, self.name = params, name

    @cached_property
    def info(self) -> dict:
        path = Path(self.params.root) / S.INFO_PATH
        try:
            info = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"{path}: cannot read a LeRobot info.json ({exc})") from exc
        if not str(info.get("codebase_version", "")).startswith("v3"):
            raise InputError(f"{path}: codebase_version {info.get('codebase_version')!r}; this "
                             f"source reads LeRobot v3.x (convert v2.1 with LeRobot's script first)")
        return info

    @cached_property
    def episodes_table(self) -> list[dict]:
        import pyarrow.parquet as pq

        self.info  # a folder that is not LeRobot v3 fails here, with the clearer message
        files = sorted((Path(self.params.root) / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
        if not files:
            raise InputError(f"{self.params.root}: no meta/episodes/chunk-*/file-*.parquet")
        rows = [r for f in files for r in pq.read_table(f).to_pylist()]
        return sorted(rows, key=lambda r: r["episode_index"])

    def num_episodes(self) -> int:
        return len(self.episodes_table)

    def camera_keys(self) -> dict[str, str]:
        """camera name -> feature key of its images (video or image dtype)."""
        keys = {k.removeprefix("observation.images."): k for k, f in self.info["features"].items()
                if f["dtype"] in ("video", "image")}
        wanted = self.params.cameras or list(keys)
        missing = [c for c in wanted if c not in keys]
        if missing:
            raise InputError(f"{self.params.root}: no cameras {missing}; it has {sorted(keys)}")
        return {c: keys[c] for c in wanted}

    def episode(self, index: int, seed: int) -> Episode:
        if not 0 <= index < self.num_episodes():
            raise InputError(f"{self.params.root}: episode {index} not in [0, {self.num_episodes()})")
        ep_row = self.episodes_table[index]
        rows = frame_rows(Path(self.params.root), self.info, ep_row)
        fps = float(self.info["fps"])
        metas = json.loads(ep_row.get("dataengine/meta") or "{}")
        cams = [self._camera(cam, key, ep_row, rows, metas.get(cam, {}))
                for cam, key in self.camera_keys().items()]
        action = _column(rows, "action")
        extra = {"lerobot_episode_index": int(ep_row["episode_index"])}
        if action is not None and action.shape[1] != 7:
            extra["lerobot_action_dim"], action = int(action.shape[1]), None  # not our 7-DoF
        state_names = (self.info["features"].get("observation.state", {}).get("names") or [])
        return Episode(
            episode_id=f"{self.name}-{index:06d}", source=self.name, seed=seed, fps=fps,
            instruction=(ep_row.get("tasks") or [""])[0],
            embodiment=self.params.embodiment or self.info.get("robot_type") or "unknown",
            cameras=cams, state=_column(rows, "observation.state"),
            state_names=list(state_names) if isinstance(state_names, list) else [],
            action=action, ee_pose=_column(rows, "observation.ee_pose", np.float64),
            keyframes=list(ep_row.get("dataengine/keyframes") or []), extra=extra)

    def _camera(self, cam, key, ep_row, rows, meta) -> CameraClip:
        rgb = read_frames(Path(self.params.root), self.info, key, ep_row, rows)
        T, H, W = rgb.shape[:3]
        K = _column(rows, S.K_key(cam), np.float64)
        provenance = {}
        if K is None:
            K = geometry.intrinsics_from_fov(W, H, self.params.fov_deg)
            provenance["K"] = {"name": "fov_guess", "params": {"fov_deg": self.params.fov_deg}}
        else:
            K = K[0]
        pose = _column(rows, S.pose_key(cam), np.float64)
        depth = _column(rows, S.depth_key(cam))
        kind = meta.get("depth", {}).get("kind", "metric")
        labels = {int(k): v for k, v in meta.get("segmentation", {}).get("labels", {}).items()}
        provenance.update(meta.get("provenance", {}).get("estimators", {}))
        return CameraClip(name=cam, rgb=rgb, K=K,
                          T_world_cam=pose if pose is not None else np.tile(np.eye(4), (T, 1, 1)),
                          depth=depth, depth_kind=kind, normal=_column(rows, S.normal_key(cam)),
                          valid=None if depth is None or kind != "metric" else depth > 0,
                          segmentation_labels=labels, provenance=provenance)


def _column(rows: dict, key: str, dtype=np.float32) -> np.ndarray | None:
    return None if key not in rows else np.asarray(rows[key], dtype)
