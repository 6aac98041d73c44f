"""MCAP robot logs written with the real mcap writers and ROS 2 message definitions, read back
through the source, `dataengine build` and the loader."""

import numpy as np
import pytest

from dataengine import open_dataset
from dataengine.build import build
from dataengine.errors import InputError
from dataengine.recipe import parse_recipe
from dataengine.sources import make_source
from tests.conftest import tiny_recipe
from tests.dataengine.sources.mcap_media import K_TEST, LogWriter, write_robot_log
from tests.dataengine.sources.real_media import H, W, plane_depth_mm, sliding_frames

TIMES = [100 + 0.1 * i for i in range(6)]


def log(tmp_path, name="log.mcap", n=6, times=None, **kw):
    return write_robot_log(tmp_path / name, sliding_frames(n), plane_depth_mm(n), times or TIMES[:n], **kw)


def source(path, **params):
    return make_source("mcap", "m", {"paths": [str(path)], **params})


@pytest.mark.parametrize("colour,exact", [("raw", True), ("bgr8", True), ("png", True), ("jpeg", False)])
@pytest.mark.parametrize("depth", ["16UC1", "32FC1", "compressed"])
def test_colour_and_depth_encodings(tmp_path, colour, exact, depth):
    ep = source(log(tmp_path, colour=colour, depth=depth)).episode(0, 0)
    cam = ep.cameras[0]
    grey = lambda x: x.astype(float) @ [0.299, 0.587, 0.114]  # noqa: E731 - JPEG keeps brightness
    err = np.abs(grey(cam.rgb) - grey(sliding_frames(6))).mean()
    assert err == 0 if exact else err < 4
    np.testing.assert_allclose(cam.depth, plane_depth_mm(6) / 1000, atol=1e-6)
    assert cam.depth_kind == "metric" and cam.provenance["depth"]["name"] == "sensor"
    np.testing.assert_array_equal(cam.K, K_TEST)


def test_joint_states_camera_info_and_instruction_topic(tmp_path):
    ep = source(log(tmp_path), instruction_topic="/task/instruction", embodiment="franka").episode(0, 0)
    assert ep.state_names == ["j1", "j2"] and ep.state.shape == (6, 2)
    np.testing.assert_allclose(ep.state[:, 0], 0.1 * np.arange(6), atol=1e-6)
    assert ep.instruction == "pick up the cube" and ep.embodiment == "franka"
    assert ep.extra["intrinsics"] == "camera info /camera/color/camera_info"
    assert ep.extra["topics"]["depth"] == "/camera/aligned_depth_to_color/image_raw"


def test_split_by_gap_and_by_marker(tmp_path):
    times = TIMES + [110 + 0.1 * i for i in range(4)]
    path = log(tmp_path, n=10, times=times, markers=[(99.5, "start"), (100.25, "start"), (109, "start")])
    by_gap = source(path, split="gap", gap_s=1.0)
    assert by_gap.num_episodes() == 2
    assert [by_gap.episode(i, 0).num_frames for i in range(2)] == [6, 4]
    by_marker = source(path, split="marker", marker_topic="/episode_marker", min_frames=2)
    assert [by_marker.episode(i, 0).num_frames for i in range(by_marker.num_episodes())] == [3, 3, 4]
    assert by_marker.episode(2, 0).extra["episode_in_file"] == 2


def test_resample_to_frame_count(tmp_path):
    ep = source(log(tmp_path), num_frames=3, resize=[16, 24]).episode(0, 0)
    cam = ep.cameras[0]
    assert cam.rgb.shape == (3, 16, 24, 3) and cam.depth.shape == (3, 16, 24)
    assert ep.extra["frame_indices"] == [0, 2, 5] and ep.state.shape == (3, 2)
    assert cam.K[0, 0] == pytest.approx(20.0)


def _two_cameras(tmp_path):
    path = tmp_path / "two.mcap"
    w = LogWriter(path)
    for i, t in enumerate(TIMES[:3]):
        w.image("/left/image", t, sliding_frames(3)[i], "rgb8")
        w.image("/right/image", t, sliding_frames(3)[i], "rgb8")
    w.close()
    return path


def test_ambiguous_topics_list_candidates_and_options_name_one(tmp_path):
    path = _two_cameras(tmp_path)
    with pytest.raises(InputError, match="several colour image topics: /left/image, /right/image; "
                                         "name one with color_topic"):
        source(path).episode(0, 0)
    ep = source(path, color_topic="/right/image").episode(0, 0)
    assert ep.cameras[0].rgb.shape == (3, H, W, 3) and ep.cameras[0].depth is None
    assert "assumed" in ep.extra["intrinsics"]


def test_bad_logs_name_file_topic_and_frame(tmp_path):
    path = log(tmp_path)
    with pytest.raises(InputError, match="log.mcap: depth_topic '/nope' is not in the log; topics: "):
        source(path, depth_topic="/nope").episode(0, 0)
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(InputError, match="empty.mcap: empty file"):
        source(tmp_path / "empty.mcap").episode(0, 0)
    data = path.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="cut.mcap: .*(truncated|not a readable)"):
        source(tmp_path / "cut.mcap").episode(0, 0)
    w = LogWriter(tmp_path / "bayer.mcap")
    w.image("/cam/image", 100.0, sliding_frames(1)[0][..., 0].copy(), "bayer_rggb8")
    w.close()
    with pytest.raises(InputError, match=r"bayer.mcap: topic '/cam/image' frame 0: unknown image "
                                         r"encoding 'bayer_rggb8'; supported: .*rgb8"):
        source(tmp_path / "bayer.mcap").episode(0, 0)
    w = LogWriter(tmp_path / "nocolour.mcap")
    w.image("/cam/depth", 100.0, plane_depth_mm(1)[0], "16UC1")
    w.close()
    with pytest.raises(InputError, match="nocolour.mcap: no colour image topic found"):
        source(tmp_path / "nocolour.mcap").episode(0, 0)


def test_mismatched_depth_size_names_the_topic(tmp_path):
    w = LogWriter(tmp_path / "mis.mcap")
    for i, t in enumerate(TIMES[:2]):
        w.image("/cam/color", t, sliding_frames(2)[i], "rgb8")
        w.image("/cam/depth", t, plane_depth_mm(1, 16, 16)[0], "16UC1")
    w.close()
    with pytest.raises(InputError, match="topic '/cam/depth' frame 0: depth is 16x16, colour is 48x32"):
        source(tmp_path / "mis.mcap").episode(0, 0)


def test_bad_log_in_gap_index_fails_only_its_episode(tmp_path):
    log(tmp_path, "good.mcap")
    (tmp_path / "bad.mcap").write_bytes(b"\x89MCAP0\r\n garbage")
    src = source(tmp_path, split="gap")
    assert src.num_episodes() == 2
    with pytest.raises(InputError, match="bad.mcap: not a readable MCAP log"):
        src.episode(0, 0)
    assert src.episode(1, 0).num_frames == 6


def test_build_mcap_with_normals_and_flow_then_load(tmp_path):
    log(tmp_path, "a.mcap")
    log(tmp_path, "b.mcap", instruction="stack the cups")
    recipe = tiny_recipe(
        sources=[{"name": "robot", "type": "mcap", "params": {
            "paths": [str(tmp_path)], "instruction_topic": "/task/instruction", "embodiment": "ur5"}}],
        annotators=[{"type": "depth", "params": {"estimator": "sensor"}},
                    {"type": "normals", "params": {"estimator": "from_depth"}},
                    {"type": "flow", "params": {"estimator": "opencv_dis"}}],
        splits={"train": 1.0})
    summary = build(parse_recipe(recipe), tmp_path / "ds", progress=False)
    assert summary.samples == 2
    items = sorted(open_dataset(tmp_path / "ds"), key=lambda it: it["key"])
    assert [it["instruction"] for it in items] == ["pick up the cube", "stack the cups"]
    it = items[0]
    assert it["depth_kind"] == "metric" and it["normal"].shape == (6, 3, H, W)
    assert it["flow"].shape == (6, 2, H, W) and it["state"].shape == (6, 2)
    np.testing.assert_allclose(it["K"].numpy(), K_TEST)
    np.testing.assert_allclose(it["depth"][:, 0].numpy(), plane_depth_mm(6) / 1000, atol=6e-5)
