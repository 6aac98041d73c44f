import json

import numpy as np
import pytest

from dataengine import codecs
from dataengine.errors import FormatError
from dataengine.format import Encoding, decode_sample, encode_clip
from dataengine.sources import make_source


@pytest.fixture
def episode():
    return make_source("procedural", "proc", {"frames": 4, "height": 16, "width": 20}).episode(3, 11)


def _members(sample):
    return {k: v for k, v in sample.items() if k != "__key__"}


def test_round_trip_within_documented_error(episode):
    cam = episode.cameras[0]
    sample = encode_clip(episode, cam, "train", Encoding(), {"recipe_hash": "h"})
    assert sample["__key__"] == "proc-000003_front"
    out = decode_sample(_members(sample), "test")
    assert np.array_equal(out["rgb"], cam.rgb)
    valid = cam.depth > 0
    assert np.array_equal(out["depth_valid"], valid)
    assert np.abs(out["depth"] - cam.depth).max() <= 0.5e-4 + 1e-6   # <= 0.05 mm
    assert np.abs(out["normal"] - cam.normal).max() <= 2e-5
    assert np.array_equal(out["segmentation"], cam.segmentation)
    meta = out["meta"]
    assert meta["episode_id"] == "proc-000003" and meta["camera"] == "front"
    assert np.allclose(meta["K"], cam.K) and np.allclose(meta["T_world_cam"], cam.T_world_cam)
    assert np.allclose(meta["action"], episode.action) and meta["depth"]["kind"] == "metric"


def test_only_asked_modalities_are_decoded(episode):
    sample = _members(encode_clip(episode, episode.cameras[0], "train", Encoding(), {}))
    sample["depth.png"] = b"garbage"   # never decoded when depth is not asked for
    out = decode_sample(sample, "test", modalities=["rgb"])
    assert "rgb" in out and "depth" not in out and "normal" not in out
    with pytest.raises(FormatError, match="depth.png"):
        decode_sample(sample, "test", modalities=["depth"])


def test_depth_out_of_16bit_range_falls_back_to_lossless(episode):
    cam = episode.cameras[0]
    cam.depth = cam.depth.copy()
    cam.depth[0, 0, 0] = 50.0  # 49 m of range cannot be 0.1 mm steps in 16 bits
    cam.valid = cam.depth > 0
    sample = encode_clip(episode, cam, "train", Encoding(), {})
    assert "depth.npy" in sample
    out = decode_sample(_members(sample), "test")
    assert np.array_equal(out["depth"], np.where(cam.depth > 0, cam.depth, 0))


def test_relative_depth_kind_round_trip(episode):
    cam = episode.cameras[1]
    cam.depth = np.linspace(0, 1, cam.depth.size, dtype=np.float32).reshape(cam.depth.shape)
    cam.depth_kind, cam.valid = "relative", np.ones(cam.depth.shape, bool)
    out = decode_sample(_members(encode_clip(episode, cam, "train", Encoding(), {})), "test")
    assert out["meta"]["depth"]["kind"] == "relative"
    assert np.abs(out["depth"] - cam.depth).max() <= 0.0005  # 0.05 % of the [0, 1] range


def test_unknown_members_ignored_newer_major_rejected(episode):
    sample = _members(encode_clip(episode, episode.cameras[0], "train", Encoding(), {}))
    sample["future_modality.bin"] = b"\x00" * 10
    decode_sample(sample, "test")
    meta = json.loads(sample["meta.json"])
    meta["format_version"] = "2.0"
    sample["meta.json"] = json.dumps(meta).encode()
    with pytest.raises(FormatError, match="newer than this reader"):
        decode_sample(sample, "shard-x: sample y")


def test_h264_rgb_is_deterministic_and_close(episode):
    pytest.importorskip("av")
    ep = make_source("procedural", "proc", {"frames": 4, "height": 32, "width": 32}).episode(0, 1)
    a = encode_clip(ep, ep.cameras[0], "train", Encoding(rgb="h264"), {})
    b = encode_clip(ep, ep.cameras[0], "train", Encoding(rgb="h264"), {})
    assert a["rgb.mp4"] == b["rgb.mp4"]
    out = decode_sample(_members(a), "test", ["rgb"])
    assert out["rgb"].shape == ep.cameras[0].rgb.shape
    assert np.abs(out["rgb"].astype(int) - ep.cameras[0].rgb).mean() < 6


def test_png_decoder_rejects_wrong_layout():
    png = codecs.encode_png(np.zeros((3, 5, 4), np.uint8))
    with pytest.raises(ValueError, match="expected 2 stacked frames"):
        codecs.decode_png(png, 2, 1, np.uint8)
