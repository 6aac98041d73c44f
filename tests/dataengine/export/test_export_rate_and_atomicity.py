"""Exports are atomic and resample to LeRobot's single integer frame rate."""

import json
import subprocess
import sys

import pytest

pytest.importorskip("pyarrow")

from dataengine.build import build  # noqa: E402
from dataengine.recipe import parse_recipe  # noqa: E402
from tests.conftest import tiny_recipe  # noqa: E402


@pytest.fixture(scope="module")
def odd_fps_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("odd") / "ds"
    src = {"name": "proc", "type": "procedural", "episodes": 2,
           "params": {"frames": 9, "height": 16, "width": 16, "fps": 7.5, "cameras": ["front"]}}
    build(parse_recipe(tiny_recipe(sources=[src], splits={"train": 1.0})), out, progress=False)
    return out


def cli(*args):
    return subprocess.run([sys.executable, "-m", "dataengine.cli", *map(str, args)],
                          capture_output=True, text=True)


def test_non_integer_fps_fails_cleanly_without_partial_output(odd_fps_dataset, tmp_path):
    proc = cli("export", odd_fps_dataset, "--to", "lerobot", tmp_path / "lr")
    assert proc.returncode == 2 and "--fps" in proc.stderr and "7.5" in proc.stderr
    assert list(tmp_path.iterdir()) == []          # nothing under the final name, no temp left


def test_fps_option_resamples_every_stream(odd_fps_dataset, tmp_path):
    proc = cli("export", odd_fps_dataset, "--to", "lerobot", tmp_path / "lr", "--fps", "5")
    assert proc.returncode == 0, proc.stderr
    info = json.loads((tmp_path / "lr" / "meta" / "info.json").read_text())
    # 9 frames at 7.5 fps last 1.2 s: 6 frames at 5 fps, per episode.
    assert info["fps"] == 5 and info["total_frames"] == 12 and info["total_episodes"] == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lr"]


def test_existing_output_is_refused(odd_fps_dataset, tmp_path):
    (tmp_path / "x.mcap").write_bytes(b"mine")
    proc = cli("export", odd_fps_dataset, "--to", "mcap", tmp_path / "x.mcap")
    assert proc.returncode == 2 and (tmp_path / "x.mcap").read_bytes() == b"mine"
