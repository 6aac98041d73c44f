"""`export --to mcap`: read back with the mcap reader; protobuf messages decoded from the schemas
the file itself carries (what Foxglove does), so no foxglove-specific reader is involved."""

from __future__ import annotations

import json
from collections import Counter, defaultdict

import cv2
import numpy as np
import pytest
from google.protobuf import descriptor_pb2, message_factory
from mcap.reader import make_reader

from dataengine import cli
from dataengine.loader import open_dataset

pytest.importorskip("foxglove")


def _decoders(summary):
    """schema id -> protobuf message class, built from the FileDescriptorSet in each schema."""
    out = {}
    for sid, schema in summary.schemas.items():
        if schema.encoding == "protobuf":
            fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
            out[sid] = message_factory.GetMessages(list(fds.file))[schema.name]
    return out


def _read(path):
    topics = defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        decode = _decoders(summary)
        for schema, channel, msg in reader.iter_messages(log_time_order=True):
            value = decode[schema.id].FromString(msg.data) if schema.encoding == "protobuf" \
                else json.loads(msg.data)
            topics[channel.topic].append((msg.log_time, schema.name, value))
    return topics


@pytest.fixture(scope="module")
def exported(built_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("mcap") / "tiny.mcap"
    assert cli.main(["export", str(built_dataset), "--to", "mcap", str(out)]) == 0
    return _read(out)


def test_topics_schemas_and_counts(exported):
    frames = 6 * 6  # 6 episodes x 6 frames
    schemas = {t: {s for _, s, _ in v} for t, v in exported.items()}
    for cam in ("front", "left"):
        assert schemas[f"/{cam}/rgb"] == {"foxglove.CompressedImage"}
        assert schemas[f"/{cam}/depth"] == {"foxglove.RawImage"}
        assert schemas[f"/{cam}/normal"] == {"foxglove.CompressedImage"}
        assert schemas[f"/{cam}/calibration"] == {"foxglove.CameraCalibration"}
        assert len(exported[f"/{cam}/rgb"]) == frames
    assert schemas["/tf"] == {"foxglove.FrameTransforms"}
    assert len(exported["/tf"]) == frames and len(exported["/episode"]) == 6
    times = [t for t, _, _ in exported["/tf"]]
    assert times == sorted(times) and len(set(times)) == frames  # episodes follow each other


def test_images_depth_and_calibration_match_the_dataset(built_dataset, exported):
    item = next(iter(open_dataset(built_dataset)))
    cam = item["camera"]
    rgb_msg = exported[f"/{cam}/rgb"][0][2]
    rgb = cv2.cvtColor(cv2.imdecode(np.frombuffer(rgb_msg.data, np.uint8), cv2.IMREAD_COLOR),
                       cv2.COLOR_BGR2RGB)
    assert rgb_msg.format == "png" and rgb_msg.frame_id == f"{cam}_optical"
    np.testing.assert_array_equal(rgb, item["rgb"][0].permute(1, 2, 0).numpy())
    d_msg = exported[f"/{cam}/depth"][0][2]
    assert d_msg.encoding == "32FC1" and d_msg.step == 4 * d_msg.width
    depth = np.frombuffer(d_msg.data, np.float32).reshape(d_msg.height, d_msg.width)
    np.testing.assert_array_equal(depth, item["depth"][0, 0].numpy())
    cal = exported[f"/{cam}/calibration"][0][2]
    np.testing.assert_allclose(np.reshape(cal.K, (3, 3)), item["K"].numpy(), rtol=1e-6)
    assert (cal.width, cal.height) == (item["rgb"].shape[-1], item["rgb"].shape[-2])


def test_transforms_are_camera_poses(built_dataset, exported):
    item = next(iter(open_dataset(built_dataset)))
    tf = exported["/tf"][0][2].transforms
    by_child = {t.child_frame_id: t for t in tf}
    assert set(by_child) == {"front_optical", "left_optical", "end_effector"}
    t = by_child[f"{item['camera']}_optical"]
    assert t.parent_frame_id == "world"
    T = item["T_world_cam"][0].double().numpy()
    np.testing.assert_allclose([t.translation.x, t.translation.y, t.translation.z], T[:3, 3],
                               atol=1e-6)
    q = np.array([t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w])
    x, y, z, w = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    np.testing.assert_allclose(R, T[:3, :3], atol=1e-6)


def test_episode_and_action_json(exported):
    first = exported["/episode"][0][2]
    assert first["cameras"] == ["front", "left"] and first["instruction"]
    actions = Counter(len(v["action"]) for _, _, v in exported["/action"])
    assert actions == {7: 36}
