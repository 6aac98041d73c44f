"""`world-model reconstruct` into a folder an earlier run wrote: the earlier run's clips and
summary.json are removed when a run starts, summary.json is written last, so the folder never
claims clips that this run did not write, and a killed run leaves no summary.json at all."""

import json
import signal
import subprocess
import sys
import time

import pytest

from world_model.cli import main


def _build(out, episodes, frames, height, width, cameras):
    from dataengine.build import build
    from dataengine.recipe import parse_recipe
    from tests.conftest import tiny_recipe

    src = {"name": "proc", "type": "procedural", "episodes": episodes,
           "params": {"frames": frames, "height": height, "width": width, "cameras": cameras}}
    build(parse_recipe(tiny_recipe(sources=[src])), out, progress=False)
    return out


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return _build(tmp_path_factory.mktemp("wmo") / "tiny", 4, 6, 24, 32, ["front", "left"])


def _clip_folders(out):
    return sorted(p.name for p in out.iterdir() if p.is_dir() and (p / "depth.npy").exists())


def test_second_run_with_fewer_samples_leaves_only_its_clips(dataset, tmp_path, capsys):
    out = tmp_path / "rec"
    assert main(["reconstruct", str(dataset), "--out", str(out), "--samples", "3"]) == 0
    (out / "notes.txt").write_text("mine")                 # the user's own files stay
    (out / "mine").mkdir()
    (out / "mine" / "depth.npy").write_bytes(b"not a clip's")
    (out / "mine" / "readme.md").write_text("a folder with other files is not a clip folder")
    assert main(["reconstruct", str(dataset), "--out", str(out), "--samples", "1", "--no-ply"]) == 0
    summary = json.loads((out / "summary.json").read_text())["clips"]
    assert len(summary) == 1
    assert _clip_folders(out) == sorted([*summary, "mine"])
    (key,) = summary
    assert sorted(p.name for p in (out / key).iterdir()) == ["depth.npy"]   # the first run's PLYs are gone
    assert (out / "notes.txt").read_text() == "mine" and (out / "mine" / "readme.md").exists()


@pytest.fixture(scope="module")
def slow_dataset(tmp_path_factory):
    """Clips that take a while each, so that a run can be killed between two of them."""
    return _build(tmp_path_factory.mktemp("wmslow") / "ds", 6, 16, 72, 96, ["front"])


def test_killed_run_leaves_no_summary(slow_dataset, tmp_path):
    from dataengine import open_dataset

    keys = [it["key"] for it in open_dataset(slow_dataset, modalities=["depth"])]
    out = tmp_path / "rec"
    assert main(["reconstruct", str(slow_dataset), "--out", str(out), "--samples", "1", "--no-ply"]) == 0
    assert (out / "summary.json").exists()
    proc = subprocess.Popen([sys.executable, "-m", "world_model.cli", "reconstruct", str(slow_dataset),
                             "--out", str(out), "--no-ply"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while proc.poll() is None and time.time() < deadline:
        if (out / keys[1] / "depth.npy").exists():      # mid-way: the second clip is written
            proc.send_signal(signal.SIGKILL)
            break
        time.sleep(0.002)
    assert proc.wait() == -signal.SIGKILL, "the run finished before it could be killed"
    assert not (out / "summary.json").exists()           # nothing claims the run completed
    assert not list(out.glob(".summary.json.*"))


def test_a_rejected_run_creates_no_output(tmp_path):
    """Relative depth without --near/--far is refused before --out exists."""
    import numpy as np

    from dataengine.episode import CameraClip, Episode
    from dataengine.episode_writer import write_episodes

    T, H, W = 3, 8, 8
    normal = np.zeros((T, H, W, 3), np.float32)
    normal[..., 2] = -1
    cam = CameraClip("c", np.zeros((T, H, W, 3), np.uint8), np.array([[8.0, 0, 4], [0, 8.0, 4], [0, 0, 1]]),
                     np.tile(np.eye(4), (T, 1, 1)), depth=np.full((T, H, W), 0.5, np.float32), depth_kind="relative",
                     normal=normal)
    data = write_episodes([Episode("e-000000", "e", 0, 10.0, "", "", [cam])], tmp_path / "ds", "t")
    assert main(["reconstruct", str(data), "--out", str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out").exists()


def test_frames_and_size_are_chosen(slow_dataset, tmp_path):
    import json

    assert main(["reconstruct", str(slow_dataset), "--out", str(tmp_path / "r"), "--samples", "1",
                 "--num-frames", "3", "--resize", "16", "20", "--no-ply"]) == 0
    clip = next(iter(json.loads((tmp_path / "r" / "summary.json").read_text())["clips"].values()))
    assert (clip["frames"], clip["height"], clip["width"]) == (3, 16, 20)
    assert main(["reconstruct", str(slow_dataset), "--out", str(tmp_path / "x"), "--num-frames", "0"]) == 2
