"""`export --to lerobot`: the folder against LeRobot v3.0's documented layout, and loaded by the
real LeRobotDataset where lerobot is importable (or LEROBOT_PYTHON names an interpreter that has it)."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import av
import numpy as np
import pyarrow.parquet as pq
import pytest

from dataengine import cli

CAMS = ("front", "left")
LOAD_SCRIPT = Path(__file__).with_name("lerobot_load.py")


@pytest.fixture(scope="session")
def lerobot_export(built_dataset, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("lerobot") / "tiny"
    assert cli.main(["export", str(built_dataset), "--to", "lerobot", str(out)]) == 0
    return out


def test_layout_and_info(lerobot_export):
    info = json.loads((lerobot_export / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 10
    assert (info["total_episodes"], info["total_frames"]) == (6, 36)
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    for cam in CAMS:
        video = info["features"][f"observation.images.{cam}"]
        assert video["dtype"] == "video" and video["shape"] == [24, 32, 3]
        assert video["info"]["video.codec"] == "h264" and not video["info"]["video.is_depth_map"]
        assert info["features"][f"observation.depth.{cam}"]["shape"] == [24, 32]
        assert info["features"][f"observation.normal.{cam}"]["shape"] == [24, 32, 3]
        assert (lerobot_export / f"videos/observation.images.{cam}/chunk-000/file-000.mp4").is_file()
    for name in ("meta/stats.json", "meta/tasks.parquet", "meta/episodes/chunk-000/file-000.parquet",
                 "data/chunk-000/file-000.parquet"):
        assert (lerobot_export / name).is_file()
    assert sum(int(b) - int(a) for a, b in (r.split(":") for r in info["splits"].values())) == 6


def test_tables_follow_the_features(lerobot_export):
    info = json.loads((lerobot_export / "meta/info.json").read_text())
    data = pq.read_table(lerobot_export / "data/chunk-000/file-000.parquet")
    non_video = {k for k, f in info["features"].items() if f["dtype"] != "video"}
    assert set(data.column_names) == non_video and data.num_rows == 36
    assert data.column("index").to_pylist() == list(range(36))
    eps = pq.read_table(lerobot_export / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["episode_index"] for e in eps] == list(range(6))
    for e in eps:
        assert e["dataset_to_index"] - e["dataset_from_index"] == e["length"] == 6
        for cam in CAMS:
            key = f"videos/observation.images.{cam}"
            assert e[f"{key}/to_timestamp"] - e[f"{key}/from_timestamp"] == pytest.approx(0.6)
    tasks = pq.read_table(lerobot_export / "meta/tasks.parquet")
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]
    assert {t for e in eps for t in e["tasks"]} == set(tasks.column("task").to_pylist())
    stats = json.loads((lerobot_export / "meta/stats.json").read_text())
    assert np.asarray(stats["observation.images.front"]["mean"]).shape == (3, 1, 1)
    assert np.asarray(stats["action"]["std"]).shape == (7,)
    assert stats["observation.depth.front"]["min"] == [[0.0]] or \
        np.asarray(stats["observation.depth.front"]["min"]).min() >= 0


def test_video_timestamps_are_exact(lerobot_export):
    with av.open(str(lerobot_export / "videos/observation.images.front/chunk-000/file-000.mp4")) as c:
        times = [f.time for f in c.decode(video=0)]
    assert times == pytest.approx([i / 10 for i in range(36)])


def _lerobot_python() -> str | None:
    if importlib.util.find_spec("lerobot") is not None:
        return sys.executable
    return os.environ.get("LEROBOT_PYTHON")


@pytest.mark.skipif(_lerobot_python() is None,
                    reason="lerobot not importable and LEROBOT_PYTHON not set (docs/interchange.md)")
def test_real_lerobot_dataset_loads_the_export(lerobot_export, built_dataset):
    from dataengine.loader import open_dataset

    proc = subprocess.run([_lerobot_python(), str(LOAD_SCRIPT), str(lerobot_export)],
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "HF_HUB_OFFLINE": "1"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert (got["num_episodes"], got["num_frames"]) == (6, 36)
    first = next(iter(open_dataset(built_dataset)))  # episode 0, frame 0
    np.testing.assert_array_equal(np.asarray(got["depth_front_0"]), first["depth"][0, 0].numpy())
    np.testing.assert_allclose(np.asarray(got["K_front_0"]), first["K"].numpy())
    assert got["task_0"] == first["instruction"]
    rgb = np.asarray(got["rgb_front_0"]) * 255  # LeRobot gives float [0,1], channel-first
    assert np.abs(rgb - first["rgb"][0].numpy().astype(np.float64)).mean() < 6
