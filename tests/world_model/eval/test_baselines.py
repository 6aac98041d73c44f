"""Table 2's baselines (world_model.eval.baselines): the stand-in estimator's losses by hand, and the
learned post-hoc estimators loaded from local folders through dataengine.estimators (tiny random
networks saved as save_pretrained saves real ones)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dataengine.errors import InputError
from world_model.eval.baselines.frame_estimator import FrameNet, normal_loss, ssi_l1


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Tiny models on a shared machine: two spinning threads per process ran 13x slower than one."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def test_depth_loss_ignores_scale_and_shift_and_normal_loss_is_an_angle():
    depth = 1.0 + torch.rand(2, 8, 8)
    valid = torch.ones(2, 8, 8, dtype=torch.bool)
    unit = (depth - depth.amin(dim=(1, 2), keepdim=True)) / (depth.amax(dim=(1, 2), keepdim=True)
                                                             - depth.amin(dim=(1, 2), keepdim=True))
    assert float(ssi_l1(3.0 * unit - 2.0, depth, valid)) == pytest.approx(0, abs=1e-5)
    assert float(ssi_l1(torch.rand(2, 8, 8), depth, valid)) > 0.05
    n = torch.zeros(2, 3, 4, 4)
    n[:, 2] = -1
    assert float(normal_loss(n, n)) == pytest.approx(0, abs=1e-6)
    assert float(normal_loss(-n, n)) == pytest.approx(2.0)
    d, normals = FrameNet(4)(torch.zeros(3, 3, 12, 20))                 # any size: skips are resized
    assert d.shape == (3, 12, 20) and torch.allclose(normals.norm(dim=1), torch.ones(3, 12, 20), atol=1e-4)


def test_learned_estimators_from_local_folders(tmp_path):
    pytest.importorskip("diffusers")
    from tests.dataengine.annotators.tiny_models import save_tiny_depth_anything, save_tiny_marigold
    from world_model.eval.baselines.posthoc import PosthocEstimators

    est = PosthocEstimators(depth_weights=str(save_tiny_depth_anything(tmp_path / "da")),
                            normal_weights=str(save_tiny_marigold(tmp_path / "mn", "normals")))
    rgb = np.random.default_rng(0).integers(0, 255, (2, 16, 24, 3), dtype=np.uint8)
    K = np.array([[20.0, 0, 12], [0, 20.0, 7], [0, 0, 1]])
    out = est.estimate(rgb, K)
    assert out["depth_kind"] == "disparity" and out["depth"].shape == (2, 16, 24)
    assert out["normal"].shape == (2, 16, 24, 3)
    assert {v["name"] for v in est.describe().values()} == {"depth_anything", "marigold_normals"}
    with pytest.raises(InputError, match="--depth-weights"):
        PosthocEstimators(depth_weights=str(tmp_path / "da"))                 # normals from nowhere
    with pytest.raises(InputError, match="no such folder"):
        PosthocEstimators(depth_weights=str(tmp_path / "missing"), normal_weights=str(tmp_path / "mn"))
