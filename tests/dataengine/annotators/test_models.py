"""Model-backed estimators (transformers Depth Anything, diffusers Marigold depth and normals)
with tiny random weights saved to a folder and loaded through the user's path; temporal
consistency; the cache; clear errors for missing weights and devices."""

import json
import shutil

import numpy as np
import pytest

pytest.importorskip("transformers")
pytest.importorskip("diffusers")

from dataengine import open_dataset  # noqa: E402
from dataengine.annotators import make_annotator  # noqa: E402
from dataengine.cli import main  # noqa: E402
from dataengine.episode import CameraClip, Episode  # noqa: E402
from dataengine.errors import InputError  # noqa: E402
from dataengine.estimators import make_estimator  # noqa: E402
from dataengine.estimators.temporal import align_windows  # noqa: E402
from dataengine.geometry import intrinsics_from_fov  # noqa: E402
from tests.conftest import tiny_recipe, write_recipe  # noqa: E402
from tests.dataengine.annotators.tiny_models import (save_tiny_depth_anything,  # noqa: E402
                                                     save_tiny_marigold)
from tests.dataengine.sources.real_media import sliding_frames, write_frame_folder  # noqa: E402


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    root = tmp_path_factory.mktemp("weights")
    return {"da": save_tiny_depth_anything(root / "depth-anything-tiny"),
            "mg_depth": save_tiny_marigold(root / "marigold-depth-tiny", "depth"),
            "mg_normals": save_tiny_marigold(root / "marigold-normals-tiny", "normals")}


def clip(n=3):
    return CameraClip("main", sliding_frames(n), intrinsics_from_fov(48, 32, 60),
                      np.tile(np.eye(4), (n, 1, 1)))


def test_depth_anything_loads_local_weights_and_aligns_frames(weights):
    est = make_estimator("depth", "depth_anything", {"weights": str(weights["da"]), "batch_size": 2})
    r = est.estimate(clip())
    assert r.kind == "disparity" and r.depth.shape == (3, 32, 48) and r.depth.dtype == np.float32
    assert 0 <= r.depth.min() and r.depth.max() <= 1
    ident = est.identity()
    assert ident["weights"]["name"] == "depth-anything-tiny" and len(ident["weights"]["sha256"]) == 16
    assert "weights" not in ident["params"]      # no absolute paths in samples


def test_marigold_normals_with_latent_blending(weights):
    est = make_estimator("normals", "marigold", {"weights": str(weights["mg_normals"])})
    a, b = est.estimate(clip()), est.estimate(clip())
    np.testing.assert_array_equal(a.normal, b.normal)               # seeded: deterministic
    n = a.normal[a.valid]
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1, atol=1e-5)
    independent = make_estimator("normals", "marigold", {"weights": str(weights["mg_normals"]),
                                                         "latent_blend": 0.0}).estimate(clip())
    assert not np.array_equal(independent.normal[1:], a.normal[1:])  # frame 0 is the same
    np.testing.assert_allclose(independent.normal[0], a.normal[0], atol=1e-6)


def test_marigold_depth_is_relative(weights):
    r = make_estimator("depth", "marigold", {"weights": str(weights["mg_depth"])}).estimate(clip())
    assert r.kind == "relative" and r.depth.shape == (3, 32, 48)
    assert r.depth.min() >= 0 and r.depth.max() <= 1


def test_align_windows_removes_per_frame_scale_and_shift():
    rng = np.random.default_rng(0)
    truth = rng.uniform(1, 2, (1, 8, 8)).repeat(4, 0) + np.linspace(0, 0.1, 4)[:, None, None]
    scaled = [(t, truth[t:t + 1] * (1 + t) + 3 * t) for t in range(4)]
    aligned = align_windows(scaled, 4)
    np.testing.assert_allclose(aligned[0], truth[0], atol=1e-9)
    assert np.abs(aligned - truth).max() < 0.12                      # only the slow drift is left
    windows = [(0, truth[0:3]), (2, truth[2:4] * 5 - 1)]            # overlapping windows
    np.testing.assert_allclose(align_windows(windows, 4), truth, atol=1e-6)


def test_missing_weights_name_the_folder_and_file(tmp_path, weights):
    with pytest.raises(InputError, match=f"weights folder {tmp_path / 'nothing'} does not exist"):
        make_estimator("depth", "depth_anything", {"weights": str(tmp_path / "nothing")}).identity()
    broken = tmp_path / "da"
    shutil.copytree(weights["da"], broken)
    (broken / "model.safetensors").unlink()
    with pytest.raises(InputError, match="no weights in .*da"):
        make_estimator("depth", "depth_anything", {"weights": str(broken)}).estimate(clip())
    broken_mg = tmp_path / "mg"
    shutil.copytree(weights["mg_normals"], broken_mg)
    shutil.rmtree(broken_mg / "unet")
    with pytest.raises(InputError, match="mg/unet is missing"):
        make_estimator("normals", "marigold", {"weights": str(broken_mg)}).estimate(clip())


def test_cuda_without_a_gpu_is_a_clear_error(weights):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    est = make_estimator("depth", "depth_anything", {"weights": str(weights["da"]), "device": "cuda"})
    with pytest.raises(InputError, match="device 'cuda' asked but torch sees no CUDA"):
        est.estimate(clip())


def test_build_with_models_then_rebuild_from_cache(tmp_path, weights):
    write_frame_folder(tmp_path / "frames" / "ep0", sliding_frames(3))
    cache = tmp_path / "cache"
    recipe = tiny_recipe(
        sources=[{"name": "f", "type": "frame_folder", "params": {"paths": [str(tmp_path / "frames")]}}],
        annotators=[{"type": "depth", "params": {"estimator": "depth_anything", "cache_dir": str(cache),
                                                 "params": {"weights": str(weights["da"])}}},
                    {"type": "normals", "params": {"estimator": "marigold", "cache_dir": str(cache),
                                                   "params": {"weights": str(weights["mg_normals"])}}}],
        splits={"train": 1.0})
    path = write_recipe(tmp_path / "r.yaml", recipe)
    assert main(["build", str(path), "--out", str(tmp_path / "a"), "--quiet"]) == 0
    entries = sorted(p.name for p in cache.rglob("*.npz"))
    assert len(entries) == 2                                         # one depth, one normals
    assert main(["build", str(path), "--out", str(tmp_path / "b"), "--quiet"]) == 0
    assert sorted(p.name for p in cache.rglob("*.npz")) == entries
    shards = lambda d: [p.read_bytes() for p in sorted((d / "shards").iterdir())]  # noqa: E731
    assert shards(tmp_path / "a") == shards(tmp_path / "b")
    item = next(iter(open_dataset(tmp_path / "a", with_meta=True)))
    assert item["depth_kind"] == "disparity" and item["depth_valid"].all()
    meta = json.loads(item["meta"])
    assert meta["provenance"]["estimators"]["normal"]["name"] == "marigold_normals"
    assert meta["provenance"]["estimators"]["depth"]["weights"]["name"] == "depth-anything-tiny"


def test_missing_weights_in_a_recipe_exit_2(tmp_path, capsys):
    write_frame_folder(tmp_path / "frames" / "ep0", sliding_frames(2))
    recipe = tiny_recipe(
        sources=[{"name": "f", "type": "frame_folder", "params": {"paths": [str(tmp_path / "frames")]}}],
        annotators=[{"type": "depth", "params": {"estimator": "depth_anything",
                                                 "params": {"weights": str(tmp_path / "absent")}}}],
        splits={"train": 1.0})
    assert main(["build", str(write_recipe(tmp_path / "r.yaml", recipe)), "--out",
                 str(tmp_path / "ds"), "--quiet"]) == 2
    assert f"weights folder {tmp_path / 'absent'} does not exist" in capsys.readouterr().err
