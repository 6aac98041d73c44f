"""OpenCV dense flow (DIS, Farneback): forward/backward on frames with a known shift, the
forward-backward mask, and the stored members through build + loader."""

import numpy as np
import pytest

from dataengine.annotators import make_annotator
from dataengine.episode import CameraClip, Episode
from dataengine.estimators import make_estimator
from dataengine.estimators.flow_opencv import consistency_mask
from tests.dataengine.sources.real_media import sliding_frames


def clip_of(frames):
    T = len(frames)
    return CameraClip("main", frames, np.eye(3), np.tile(np.eye(4), (T, 1, 1)))


@pytest.mark.parametrize("name", ["opencv_dis", "opencv_farneback"])
def test_flow_recovers_a_known_shift(name):
    frames = sliding_frames(4, shift=(2, 1), height=48, width=64)
    r = make_estimator("flow", name).estimate(clip_of(frames))
    inner = (slice(None, -1), slice(8, -8), slice(8, -8))
    np.testing.assert_allclose(np.median(r.forward[inner], axis=(0, 1, 2)), [-2, -1], atol=0.25)
    np.testing.assert_allclose(np.median(r.backward[1:, 8:-8, 8:-8], axis=(0, 1, 2)), [2, 1], atol=0.25)
    assert not r.forward[-1].any() and not r.backward[0].any()
    assert r.valid[inner].mean() > 0.9 and not r.valid[-1].any()


def test_consistency_mask_rejects_disagreeing_and_outgoing_flow():
    fwd = np.full((10, 10, 2), [1.0, 0.0], np.float32)
    bwd = np.full((10, 10, 2), [-1.0, 0.0], np.float32)
    mask = consistency_mask(fwd, bwd, 0.01, 0.5)
    assert mask[:, :9].all() and not mask[:, 9].any()      # the last column flows out of the image
    bwd[5, 5] = [3.0, 3.0]                                 # where (4, 5) lands
    assert not consistency_mask(fwd, bwd, 0.01, 0.5)[5, 4]


def test_flow_annotator_fills_the_clip_and_provenance():
    ep = Episode("e-000000", "e", 0, 10.0, "", "", [clip_of(sliding_frames(3))])
    make_annotator("flow", {"estimator": "opencv_dis", "params": {"preset": "fast"}}).annotate(ep)
    cam = ep.cameras[0]
    assert cam.flow.shape == (3, 32, 48, 2) and cam.flow_backward.shape == (3, 32, 48, 2)
    assert cam.flow_valid.dtype == bool
    assert cam.provenance["flow"]["name"] == "opencv_dis"
    assert cam.provenance["flow"]["params"]["preset"] == "fast"
    ep.check()


def test_flow_members_through_build_and_loader(tmp_path):
    from dataengine.build import build
    from dataengine.format import decode_sample
    from dataengine.loader import open_dataset
    from dataengine.recipe import parse_recipe
    from dataengine.shards import iter_tar_samples
    from tests.conftest import tiny_recipe
    from tests.dataengine.sources.real_media import write_frame_folder

    write_frame_folder(tmp_path / "ep", sliding_frames(4, shift=(1, 0)))
    recipe = tiny_recipe(sources=[{"name": "f", "type": "frame_folder",
                                   "params": {"paths": [str(tmp_path / "ep")]}}],
                         annotators=[{"type": "flow", "params": {"estimator": "opencv_dis"}}],
                         splits={"train": 1.0})
    build(parse_recipe(recipe), tmp_path / "ds", progress=False)
    item = next(iter(open_dataset(tmp_path / "ds")))
    assert item["flow"].shape == (4, 2, 32, 48)
    assert float(item["flow"][0, 0, 8:-8, 8:-8].median()) == pytest.approx(-1, abs=0.25)
    shard = next((tmp_path / "ds" / "shards").glob("*.tar"))
    key, members = next(iter(iter_tar_samples(str(shard))))
    sample = decode_sample(members, key)
    assert sample["flow_backward"].shape == (4, 32, 48, 2) and sample["flow_valid"].dtype == bool
    assert sample["meta"]["format_version"] == "1.2"
