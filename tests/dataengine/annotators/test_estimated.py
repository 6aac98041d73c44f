"""The family annotators: sensor depth pass-through, normals from metric depth, if_missing and
overwrite, the result cache, and provenance."""

import numpy as np
import pytest

from dataengine import plugins
from dataengine.annotators import make_annotator
from dataengine.episode import CameraClip, Episode
from dataengine.errors import InputError
from dataengine.geometry import intrinsics_from_fov
from tests.dataengine.annotators import counting_estimator
from tests.dataengine.sources.real_media import plane_depth_mm, sliding_frames


def episode(depth=None, kind="metric"):
    rgb = sliding_frames(3)
    cam = CameraClip("main", rgb, intrinsics_from_fov(48, 32, 60), np.tile(np.eye(4), (3, 1, 1)),
                     depth=depth, depth_kind=kind)
    return Episode("e-000000", "e", 0, 10.0, "", "", [cam])


@pytest.fixture
def counting(monkeypatch):
    monkeypatch.setenv(plugins.ENV_VAR,
                       "depth_estimator:counting=tests.dataengine.annotators.counting_estimator:CountingDepth")
    counting_estimator.CALLS["n"] = 0
    return counting_estimator.CALLS


def test_sensor_depth_then_normals_from_depth():
    depth = plane_depth_mm(3).astype(np.float32) / 1000
    ep = episode(depth)
    make_annotator("depth", {"estimator": "sensor"}).annotate(ep)
    make_annotator("normals", {"estimator": "from_depth"}).annotate(ep)
    cam = ep.cameras[0]
    assert cam.depth is depth or np.array_equal(cam.depth, depth)
    assert cam.provenance["depth"]["name"] == "sensor" and cam.provenance["normal"]["name"] == "from_depth"
    # Depth grows towards the bottom rows: a plane seen from below (like a ceiling), so its
    # normal faces the camera (-z) and points down the image (+y in OpenCV axes).
    n = cam.normal[:, 4:-4, 4:-4].reshape(-1, 3).mean(0)
    assert n[2] < 0 and n[1] > 0 and abs(n[0]) < 1e-3
    ep.check()


def test_missing_sensor_depth_is_an_error_or_skipped():
    with pytest.raises(InputError, match="camera 'main'.*no sensor depth"):
        make_annotator("depth", {"estimator": "sensor"}).annotate(episode())
    ep = make_annotator("depth", {"estimator": "sensor", "if_missing": "skip"}).annotate(episode())
    assert ep.cameras[0].depth is None


def test_normals_refuse_relative_depth(counting):
    ep = make_annotator("depth", {"estimator": "counting", "cache": False}).annotate(episode())
    assert ep.cameras[0].depth_kind == "relative" and ep.cameras[0].valid.all()
    with pytest.raises(InputError, match="need metric depth.*relative"):
        make_annotator("normals", {"estimator": "from_depth"}).annotate(ep)


def test_overwrite_missing_keeps_sensor_depth(counting):
    depth = plane_depth_mm(3).astype(np.float32) / 1000
    ep = make_annotator("depth", {"estimator": "counting"}).annotate(episode(depth))
    assert ep.cameras[0].depth_kind == "metric" and counting["n"] == 0
    ep = make_annotator("depth", {"estimator": "counting", "overwrite": "always", "cache": False}
                        ).annotate(episode(depth))
    assert ep.cameras[0].depth_kind == "relative" and counting["n"] == 1


def test_cache_hits_skip_the_estimator_and_give_identical_results(tmp_path, counting):
    params = {"estimator": "counting", "cache_dir": str(tmp_path / "cache")}
    first = make_annotator("depth", params).annotate(episode()).cameras[0].depth
    second = make_annotator("depth", params).annotate(episode()).cameras[0].depth
    assert counting["n"] == 1 and np.array_equal(first, second)
    # Runtime-only options (device) share entries; real parameters do not.
    make_annotator("depth", {**params, "params": {"device": "cuda"}}).annotate(episode())
    assert counting["n"] == 1
    make_annotator("depth", {**params, "params": {"scale": 2.0}}).annotate(episode())
    assert counting["n"] == 2
    entries = list((tmp_path / "cache" / "depth").rglob("*"))
    assert [p for p in entries if p.suffix == ".npz"] and not [p for p in entries if p.suffix == ".tmp"]


def test_corrupt_cache_entry_is_recomputed(tmp_path, counting):
    params = {"estimator": "counting", "cache_dir": str(tmp_path)}
    make_annotator("depth", params).annotate(episode())
    for p in tmp_path.rglob("*.npz"):
        p.write_bytes(b"junk")
    make_annotator("depth", params).annotate(episode())
    assert counting["n"] == 2


def test_plugin_result_of_the_wrong_shape_is_named(monkeypatch, counting):
    ep = episode()
    ep.cameras[0].rgb = ep.cameras[0].rgb[:, :, :40]
    ep.cameras[0].rgb = np.ascontiguousarray(ep.cameras[0].rgb)
    ann = make_annotator("depth", {"estimator": "counting", "cache": False})
    monkeypatch.setattr(counting_estimator.CountingDepth, "estimate",
                        lambda self, clip: counting_estimator.DepthResult(np.zeros((3, 4, 4)), "relative"))
    with pytest.raises(ValueError, match="'counting' returned depth of shape \\(3, 4, 4\\)"):
        ann.annotate(ep)


def test_normals_from_depth_is_the_normals_route():
    """The alias and `normals` with `from_depth` give the same arrays and the same provenance."""
    from dataengine.annotators.estimated import NormalsAnnotator
    from dataengine.annotators.normals_from_depth import NormalsFromDepth
    from dataengine.sources.procedural import ProceduralSource

    src = ProceduralSource(ProceduralSource.Params(frames=3, height=16, width=20), "p")
    a, b = src.episode(0, seed=1), src.episode(0, seed=1)
    for ep in (a, b):
        for cam in ep.cameras:
            cam.normal = None
    NormalsFromDepth(NormalsFromDepth.Params()).annotate(a)
    NormalsAnnotator(NormalsAnnotator.Params(estimator="from_depth")).annotate(b)
    for ca, cb in zip(a.cameras, b.cameras):
        assert np.array_equal(ca.normal, cb.normal) and ca.provenance["normal"] == cb.provenance["normal"]
