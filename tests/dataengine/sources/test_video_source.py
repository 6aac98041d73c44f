"""Video files and frame folders, end to end: real files -> `dataengine build` -> the loader."""

import json

import numpy as np
import pytest

from dataengine import open_dataset
from dataengine.cli import main
from dataengine.errors import InputError
from dataengine.sources import make_source
from tests.conftest import write_recipe
from tests.dataengine.sources.real_media import (H, W, plane_depth_mm, sliding_frames,
                                                 write_frame_folder, write_video_opencv,
                                                 write_video_pyav)


@pytest.fixture
def video_folder(tmp_path):
    folder = tmp_path / "videos"
    folder.mkdir()
    write_video_pyav(folder / "a.mp4", sliding_frames(10, seed=1))
    write_video_pyav(folder / "b.mkv", sliding_frames(12, seed=2))
    write_video_opencv(folder / "c.avi", sliding_frames(9, seed=3))
    write_video_pyav(folder / "d.webm", sliding_frames(8, seed=4), codec="libvpx-vp9")
    (folder / "a.txt").write_text("push the block left\n")
    (folder / "notes.md").write_text("not a video")
    return folder


def _recipe(tmp_path, sources, **extra):
    return write_recipe(tmp_path / "r.yaml", {
        "name": "real", "seed": 0, "sources": sources, "executor": {"workers": 0},
        "shards": {"max_samples": 8, "episodes_per_task": 2}, **extra})


@pytest.mark.parametrize("backend", ["pyav", "opencv"])
def test_video_source_decodes_every_container(video_folder, backend):
    src = make_source("video", "vid", {"paths": [str(video_folder)], "backend": backend})
    assert src.num_episodes() == 4
    names = [src.episode(i, 0).extra["file"] for i in range(4)]
    assert names == ["a.mp4", "b.mkv", "c.avi", "d.webm"]
    ep = src.episode(0, 0)
    want = sliding_frames(10, seed=1)
    assert ep.cameras[0].rgb.shape == (10, H, W, 3)
    # yuv420p halves colour resolution: compare brightness, which survives the round trip
    grey = lambda x: x.astype(float) @ [0.299, 0.587, 0.114]  # noqa: E731
    assert np.abs(grey(ep.cameras[0].rgb) - grey(want)).mean() < 3


def test_resample_resize_crop_and_intrinsics(video_folder):
    src = make_source("video", "vid", {"paths": [str(video_folder / "b.mkv")], "num_frames": 5,
                                       "resize": [64, 96], "crop": [48, 48], "fov_deg": 60})
    ep = src.episode(0, 0)
    cam = ep.cameras[0]
    assert cam.rgb.shape == (5, 48, 48, 3)
    assert ep.extra["frame_indices"] == [0, 3, 6, 8, 11]     # evenly spaced over 12 frames
    assert ep.fps == pytest.approx(4 / 1.1)                   # 5 frames over 1.1 s
    fy = 0.5 * H / np.tan(np.deg2rad(30)) * 2                 # doubled by the resize
    assert cam.K[1, 1] == pytest.approx(fy) and cam.K[0, 0] == pytest.approx(fy)
    assert cam.K[0, 2] == pytest.approx(23.5) and cam.K[1, 2] == pytest.approx(23.5)
    assert "assumed" in ep.extra["intrinsics"]
    np.testing.assert_array_equal(cam.T_world_cam, np.tile(np.eye(4), (5, 1, 1)))


def test_resample_to_fps(video_folder):
    src = make_source("video", "vid", {"paths": [str(video_folder / "b.mkv")], "fps": 5})
    ep = src.episode(0, 0)
    assert ep.extra["frame_indices"] == [0, 2, 4, 6, 8, 10] and ep.fps == 5


def test_build_and_load_videos_and_frame_folders(tmp_path, video_folder):
    write_frame_folder(tmp_path / "frames" / "ep0", sliding_frames(6), plane_depth_mm(6))
    write_frame_folder(tmp_path / "frames" / "ep1", sliding_frames(7, seed=5), plane_depth_mm(7))
    recipe = _recipe(tmp_path, [
        {"name": "vids", "type": "video", "params": {
            "paths": [str(video_folder)], "num_frames": 6, "instruction_file": "sidecar",
            "instruction": "do something", "embodiment": "google robot"}},
        {"name": "folders", "type": "frame_folder", "params": {
            "paths": [str(tmp_path / "frames")], "depth_subfolder": "depth", "embodiment": "widowx"}}])
    assert main(["build", str(recipe), "--out", str(tmp_path / "ds"), "--quiet"]) == 0
    items = {it["key"]: it for it in open_dataset(tmp_path / "ds")}
    assert sorted(items) == ["folders-000000_main", "folders-000001_main", *[
        f"vids-00000{i}_main" for i in range(4)]]
    a = items["vids-000000_main"]
    assert a["rgb"].shape == (6, 3, H, W) and a["instruction"] == "push the block left"
    assert items["vids-000001_main"]["instruction"] == "do something"
    assert a["embodiment"] == "google robot" and "depth" not in a
    f = items["folders-000000_main"]
    assert f["depth_kind"] == "metric" and f["rgb"].shape == (6, 3, H, W)
    np.testing.assert_allclose(f["depth"][:, 0].numpy(), plane_depth_mm(6) / 1000, atol=6e-5)
    metas = {it["key"]: json.loads(it["meta"]) for it in open_dataset(tmp_path / "ds", with_meta=True)}
    meta = metas["folders-000000_main"]
    assert meta["provenance"]["estimators"]["depth"]["name"] == "sensor"


def test_frame_folder_instruction_index(tmp_path):
    write_frame_folder(tmp_path / "f" / "ep_a", sliding_frames(3))
    write_frame_folder(tmp_path / "f" / "ep_b", sliding_frames(3))
    index = tmp_path / "index.jsonl"
    index.write_text('{"file": "ep_a", "instruction": "open drawer"}\n'
                     '{"file": "ep_b", "instruction": "close drawer", "embodiment": "franka"}\n')
    src = make_source("frame_folder", "f", {"paths": [str(tmp_path / "f")],
                                            "instruction_file": str(index)})
    assert [src.episode(i, 0).instruction for i in range(2)] == ["open drawer", "close drawer"]
    assert src.episode(1, 0).embodiment == "franka"


BAD_VIDEOS = {
    "empty.mp4": (lambda p, good: p.write_bytes(b""), "empty file"),
    "garbage.mp4": (lambda p, good: p.write_bytes(b"\x00not a video" * 50), "cannot open"),
    "cut.mp4": (lambda p, good: p.write_bytes(good.read_bytes()[: good.stat().st_size // 2]),
                "cannot open"),
    "cut.webm": (lambda p, good: p.write_bytes(good.read_bytes()[: good.stat().st_size * 4 // 5]),
                 "truncated"),
}


@pytest.mark.parametrize("name", sorted(BAD_VIDEOS))
def test_bad_videos_name_the_file(tmp_path, video_folder, name):
    make, message = BAD_VIDEOS[name]
    good = video_folder / ("d.webm" if name.endswith(".webm") else "a.mp4")
    make(tmp_path / name, good)
    src = make_source("video", "v", {"paths": [str(tmp_path / name)]})
    with pytest.raises(InputError, match=f"{name}.*{message}"):
        src.episode(0, 0)


def test_mismatched_frame_sizes_name_the_frame(tmp_path):
    folder = write_frame_folder(tmp_path / "ep", sliding_frames(3))
    write_frame_folder(tmp_path / "small", sliding_frames(1, height=16, width=16))
    (tmp_path / "small" / "frame_0.png").rename(folder / "frame_2.png")
    src = make_source("frame_folder", "f", {"paths": [str(folder)]})
    with pytest.raises(InputError, match=r"ep/frame_2.png: frame is 16x16.*mismatched"):
        src.episode(0, 0)


def test_bad_input_stops_with_exit_2_or_is_skipped_and_counted(tmp_path, video_folder, capsys):
    (video_folder / "zero.mp4").write_bytes(b"")
    sources = [{"name": "vids", "type": "video", "params": {"paths": [str(video_folder)]}}]
    stop = _recipe(tmp_path, sources)
    assert main(["build", str(stop), "--out", str(tmp_path / "stop"), "--quiet"]) == 2
    assert "zero.mp4: empty file" in capsys.readouterr().err
    assert not (tmp_path / "stop" / "manifest.json").exists()
    skip = _recipe(tmp_path, sources, on_error="skip")
    assert main(["build", str(skip), "--out", str(tmp_path / "skip"), "--quiet"]) == 0
    manifest = json.loads((tmp_path / "skip" / "manifest.json").read_text())
    assert manifest["totals"]["failed_episodes"] == 1 and manifest["totals"]["samples"] == 4
    assert len(list(open_dataset(tmp_path / "skip"))) == 4
