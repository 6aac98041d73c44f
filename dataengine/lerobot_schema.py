"""The LeRobot v3.0 dataset layout (as LeRobot 0.4.x reads it) and this project's feature names.

    meta/info.json                                    version, fps, totals, path templates, features
    meta/stats.json                                   per-feature min/max/mean/std/count
    meta/tasks.parquet                                task string (pandas index) -> task_index
    meta/episodes/chunk-000/file-000.parquet          one row per episode: length, data/video offsets
    data/chunk-000/file-000.parquet                   one row per frame, every non-video feature
    videos/<video_key>/chunk-000/file-000.mp4         one stream per camera, episodes back to back

Feature keys (docs/interchange.md): `observation.images.<cam>` (video), `observation.depth.<cam>`
(float32 [H,W] metres, 0 = invalid), `observation.normal.<cam>` (float32 [H,W,3], OpenCV camera
frame, facing the camera), `observation.K.<cam>` ([3,3]), `observation.T_world_cam.<cam>` ([4,4]),
`observation.state`, `observation.ee_pose` ([4,4]), `action` ([7]).
"""

from __future__ import annotations

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000
DATA_FILES_SIZE_MB = 100
VIDEO_FILES_SIZE_MB = 200
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
TASKS_PATH = "meta/tasks.parquet"
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
ACTION_NAMES = ["x", "y", "z", "rx", "ry", "rz", "gripper"]

DEFAULT_FEATURES = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}


def image_key(cam: str) -> str:
    return f"observation.images.{cam}"


def depth_key(cam: str) -> str:
    return f"observation.depth.{cam}"


def normal_key(cam: str) -> str:
    return f"observation.normal.{cam}"


def K_key(cam: str) -> str:
    return f"observation.K.{cam}"


def pose_key(cam: str) -> str:
    return f"observation.T_world_cam.{cam}"


def video_feature(H: int, W: int, fps: int, codec: str, pix_fmt: str) -> dict:
    return {"dtype": "video", "shape": [H, W, 3], "names": ["height", "width", "channels"],
            "info": {"video.height": H, "video.width": W, "video.codec": codec,
                     "video.pix_fmt": pix_fmt, "video.is_depth_map": False, "video.fps": fps,
                     "video.channels": 3, "has_audio": False}}


def array_feature(shape: list[int], names=None) -> dict:
    return {"dtype": "float32", "shape": list(shape), "names": names}


def data_path(chunk: int = 0, file: int = 0) -> str:
    return DATA_PATH.format(chunk_index=chunk, file_index=file)


def video_path(key: str, chunk: int = 0, file: int = 0) -> str:
    return VIDEO_PATH.format(video_key=key, chunk_index=chunk, file_index=file)


def episodes_path(chunk: int = 0, file: int = 0) -> str:
    return EPISODES_PATH.format(chunk_index=chunk, file_index=file)
