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


def _with_flow(episode, scale=1.0):
    cam = episode.cameras[0]
    rng = np.random.default_rng(0)
    T, H, W = cam.depth.shape
    cam.flow = (rng.normal(0, 3, (T, H, W, 2)) * scale).astype(np.float32)
    cam.flow[-1] = 0
    cam.flow_backward = -cam.flow
    return cam


def test_flow_png16_round_trip_and_npy_fallback(episode):
    cam = _with_flow(episode)
    cam.flow[0, 0, 0] = (-511.9, 511.9)                  # the ends of the 16-bit range still fit
    sample = _members(encode_clip(episode, cam, "train", Encoding(), {}))
    assert "flow.png" in sample and "flow_bwd.png" in sample and "flow.npy" not in sample
    out = decode_sample(sample, "test")
    assert out["meta"]["format_version"] == "1.2"
    assert out["meta"]["flow"]["encoding"] == {"flow": "png16", "flow_backward": "png16"}
    for name, ref in (("flow", cam.flow), ("flow_backward", cam.flow_backward)):
        assert out[name].shape == ref.shape and out[name].dtype == np.float32
        assert np.abs(out[name] - ref).max() <= codecs.FLOW_STEP_PX / 2 + 1e-6
    assert np.all(out["flow"][-1] == 0)                   # zero flow is exact
    # Beyond +-512 px (or non-finite) the member falls back to lossless float32, like depth does.
    cam.flow[1, 2, 3, 0] = 700.0
    sample = _members(encode_clip(episode, cam, "train", Encoding(), {}))
    assert "flow.npy" in sample and "flow_bwd.png" in sample
    out = decode_sample(sample, "test")
    assert out["meta"]["flow"]["encoding"]["flow"] == "npy"
    assert np.array_equal(out["flow"], cam.flow)
    # encoding.flow: npy stores both losslessly
    sample = _members(encode_clip(episode, _with_flow(episode), "train", Encoding(flow="npy"), {}))
    assert "flow.npy" in sample and "flow_bwd.npy" in sample


def test_flow_png_is_smaller_and_rejects_wrong_layout(episode):
    cam = _with_flow(episode, scale=0.0)                  # a static scene: all-zero flow
    png = codecs.encode_flow_png(cam.flow)
    assert len(png) < len(codecs.encode_npy(cam.flow)) / 20
    with pytest.raises(ValueError, match="T,H,W,2"):
        codecs.encode_flow_png(cam.flow[..., :1])
    with pytest.raises(ValueError, match="outside"):
        codecs.encode_flow_png(np.full_like(cam.flow, np.nan))
    with pytest.raises(ValueError, match="stacked frames"):
        codecs.decode_flow_png(png, 3)                    # 4 frames stored, 3 asked for


def test_relative_depth_zero_is_a_value_not_invalid():
    """Relative depth of exactly 0 (the documented near value) survives without a valid mask."""
    from dataengine.episode import CameraClip, Episode
    from dataengine.format import Encoding, decode_sample, encode_clip

    rel = np.linspace(0, 1, 2 * 4 * 5, dtype=np.float32).reshape(2, 4, 5)
    cam = CameraClip("c", np.zeros((2, 4, 5, 3), np.uint8), np.eye(3), np.tile(np.eye(4), (2, 1, 1)),
                     depth=rel, depth_kind="relative")
    ep = Episode("e-000000", "e", 0, 10.0, "", "", [cam])
    members = {k: v for k, v in encode_clip(ep, cam, "train", Encoding(), {}).items() if k != "__key__"}
    out = decode_sample(members, "test")
    assert out["depth_valid"].all() and abs(out["depth"][0, 0, 0]) < 1e-5
    assert np.allclose(out["depth"], rel, atol=1e-4)
