"""`dataengine annotate PATH... --out DIR`: videos, frame folders and MCAP logs straight to a
dataset, through the same pipeline as `dataengine build`, then through the loader."""

import json

import pytest
import yaml

from dataengine import open_dataset
from dataengine.cli import main
from tests.dataengine.sources.mcap_media import LogWriter, write_robot_log
from tests.dataengine.sources.real_media import (H, W, plane_depth_mm, sliding_frames,
                                                 write_frame_folder, write_video_pyav)


@pytest.fixture
def inputs(tmp_path):
    vids = tmp_path / "in" / "videos"
    vids.mkdir(parents=True)
    write_video_pyav(vids / "a.mp4", sliding_frames(6, seed=1))
    write_video_pyav(vids / "b.webm", sliding_frames(5, seed=2), codec="libvpx-vp9")
    write_robot_log(tmp_path / "in" / "robot.mcap", sliding_frames(6), plane_depth_mm(6),
                    [100 + 0.1 * i for i in range(6)])
    write_frame_folder(tmp_path / "in" / "frames" / "ep0", sliding_frames(4, seed=3))
    return tmp_path / "in"


def test_annotate_defaults_end_to_end(tmp_path, inputs):
    out = tmp_path / "ds"
    code = main(["annotate", str(inputs / "videos"), str(inputs / "robot.mcap"), str(inputs / "frames"),
                 "--out", str(out), "--instruction", "tidy the table", "--embodiment", "widowx",
                 "--workers", "0", "--quiet"])
    assert code == 0
    items = {it["key"]: it for it in open_dataset(out)}
    assert sorted(items) == ["frames-000000_main", "logs-000000_main", "videos-000000_main",
                             "videos-000001_main"]
    log = items["logs-000000_main"]
    assert log["depth_kind"] == "metric" and log["normal"].shape == (6, 3, H, W)
    assert log["flow"].shape == (6, 2, H, W)
    vid = items["videos-000000_main"]
    assert "depth" not in vid and "normal" not in vid and vid["flow"].shape == (6, 2, H, W)
    assert vid["rgb"].shape == (6, 3, H, W)            # no resize by default
    assert vid["instruction"] == "tidy the table" and vid["embodiment"] == "widowx"
    recipe = yaml.safe_load((out / "recipe.yaml").read_text())
    assert [a["params"]["estimator"] for a in recipe["annotators"]] == ["sensor", "from_depth",
                                                                        "opencv_dis"]


def test_annotate_named_estimators_and_resampling(tmp_path, inputs):
    out = tmp_path / "ds"
    assert main(["annotate", str(inputs / "videos" / "a.mp4"), "--out", str(out), "--depth", "none",
                 "--flow", "opencv_farneback", "--set", "flow.winsize=9", "--num-frames", "3",
                 "--resize", "16", "24", "--workers", "0", "--quiet"]) == 0
    item = next(iter(open_dataset(out, with_meta=True)))
    meta = json.loads(item["meta"])
    assert item["rgb"].shape == (3, 3, 16, 24)
    assert meta["provenance"]["estimators"]["flow"]["params"]["winsize"] == 9


def test_annotate_bad_input_exits_2_unless_skipped(tmp_path, inputs, capsys):
    (inputs / "videos" / "broken.mp4").write_bytes(b"")
    args = ["annotate", str(inputs / "videos"), "--workers", "0", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 2
    assert "broken.mp4: empty file" in capsys.readouterr().err
    assert main([*args, "--out", str(tmp_path / "b"), "--on-error", "skip"]) == 0
    manifest = json.loads((tmp_path / "b" / "manifest.json").read_text())
    assert manifest["totals"]["failed_episodes"] == 1 and manifest["totals"]["samples"] == 2


def test_annotate_ambiguous_topics_and_unknown_files(tmp_path, capsys):
    w = LogWriter(tmp_path / "two.mcap")
    for i in range(3):
        w.image("/left/image", 100 + 0.1 * i, sliding_frames(3)[i], "rgb8")
        w.image("/right/image", 100 + 0.1 * i, sliding_frames(3)[i], "rgb8")
    w.close()
    args = ["annotate", str(tmp_path / "two.mcap"), "--workers", "0", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "several colour image topics: /left/image, /right/image" in err and "--color-topic" in err
    assert main([*args, "--out", str(tmp_path / "b"), "--color-topic", "/left/image"]) == 0
    (tmp_path / "notes.txt").write_text("hello")
    assert main(["annotate", str(tmp_path / "notes.txt"), "--out", str(tmp_path / "c")]) == 2
    assert "notes.txt: not a video" in capsys.readouterr().err
