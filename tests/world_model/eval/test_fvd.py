"""FVD: the Fréchet distance on hand-computed cases, and I3D weights loaded from local files (a tiny
random network saved in the test: nothing is downloaded)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dataengine.errors import InputError
from world_model.eval.fvd import SKIPPED, FVDSet, features, frechet_distance, load_i3d, preprocess
from world_model.eval.i3d import InceptionI3d


def test_frechet_distance_identical_shifted_and_scaled_sets():
    a = np.random.default_rng(0).normal(size=(50, 4))
    assert frechet_distance(a, a) == pytest.approx(0, abs=1e-6)
    shift = np.array([1.0, -2.0, 0.5, 0.0])
    assert frechet_distance(a, a + shift) == pytest.approx(np.sum(shift ** 2), rel=1e-6)
    # b = 2a: S_b = 4 S_a, (S_a S_b)^(1/2) = 2 S_a, so FD = |mu_a|^2 + tr(S_a).
    expected = np.sum(a.mean(0) ** 2) + np.trace(np.cov(a, rowvar=False))
    assert frechet_distance(a, 2 * a) == pytest.approx(expected, rel=1e-6)
    with pytest.raises(ValueError, match="two"):
        frechet_distance(a[:1], a)


def test_preprocess_resizes_scales_and_stretches_short_clips():
    v = np.zeros((5, 20, 30, 3), np.uint8)
    v[2] = 255
    x = preprocess(v)
    assert x.shape == (3, 16, 224, 224) and float(x.min()) == -1 and float(x.max()) == pytest.approx(1)
    assert torch.equal(x[:, 6], x[:, 7]) and float(x[:, 6].max()) == pytest.approx(1)   # frame 2 repeated


@pytest.fixture(scope="module")
def tiny_i3d(tmp_path_factory):
    torch.manual_seed(0)
    net = InceptionI3d(num_classes=7, width=1 / 16).eval()
    folder = tmp_path_factory.mktemp("i3d")
    # The layouts people publish: a plain state dict, and a DataParallel checkpoint under "state_dict".
    torch.save(net.state_dict(), folder / "i3d_pretrained_400.pt")
    torch.save({"state_dict": {"module." + k: v for k, v in net.state_dict().items()}}, folder / "wrapped.pth")
    return net, folder


def test_state_dicts_load_key_for_key(tiny_i3d):
    net, folder = tiny_i3d
    video = np.random.default_rng(1).integers(0, 255, (16, 24, 24, 3), dtype=np.uint8)
    want = features(net, [video])
    for name in ("i3d_pretrained_400.pt", "wrapped.pth"):
        loaded = load_i3d(folder / name)
        assert loaded.num_classes == 7 and loaded.width == pytest.approx(1 / 16)
        assert np.allclose(features(loaded, [video]), want)


def test_bad_files_are_named_errors(tiny_i3d, tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_i3d(tmp_path / "missing.pt")
    torch.save({"conv.weight": torch.zeros(1)}, tmp_path / "other.pt")
    with pytest.raises(InputError, match="not an InceptionI3d state dict"):
        load_i3d(tmp_path / "other.pt")
    torch.jit.save(torch.jit.script(torch.nn.Linear(2, 2)), tmp_path / "i3d_torchscript.pt")
    with pytest.raises(InputError, match="TorchScript"):
        load_i3d(tmp_path / "i3d_torchscript.pt")


def test_fvd_set_identical_videos_give_zero_and_without_weights_it_says_skipped(tiny_i3d):
    _, folder = tiny_i3d
    rng = np.random.default_rng(2)
    videos = [rng.integers(0, 255, (8, 16, 16, 3), dtype=np.uint8) for _ in range(3)]
    fvd = FVDSet(folder / "i3d_pretrained_400.pt")
    for v in videos:
        fvd.add("truth", v)
        fvd.add("same", v)
        fvd.add("grey", np.full_like(v, 128))
    s = fvd.scores()
    assert s["same"] == pytest.approx(0, abs=1e-4) and s["grey"] > 0 and s["videos"] == 3
    assert FVDSet(None).scores() == {"status": SKIPPED}
