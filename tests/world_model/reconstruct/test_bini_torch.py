"""The torch backend of normal integration gives the NumPy backend's results (CPU here; CUDA when
present)."""

import numpy as np
import pytest

from world_model.common.metrics import made
from world_model.reconstruct.bini import REFERENCE_SOLVER, BiniProblem, bini, solve_bini
from world_model.reconstruct.diligent import diligent_dir, load_object

from tests.world_model.reconstruct.test_bini import H, K, W, _plane, _sphere_on_wall

torch = pytest.importorskip("torch")
DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def _both(normal, mask, **kw):
    problem = BiniProblem(normal, mask, K)
    ref = solve_bini(problem, **kw)
    return ref, [solve_bini(problem, backend="torch", device=d, **kw) for d in DEVICES]


@pytest.mark.parametrize("solver", [{}, {"refresh": False}, REFERENCE_SOLVER])
def test_torch_backend_matches_numpy_across_a_discontinuity(solver):
    depth, n = _sphere_on_wall()
    ref, outs = _both(n, np.ones((H, W), bool), k=2.0, **solver)
    assert ref.iterations > 3
    for out in outs:
        assert abs(out.iterations - ref.iterations) <= 1
        # without data terms depth is defined up to scale: compare log-depth up to its mean
        a, b = out.log_depth - out.log_depth.mean(), ref.log_depth - ref.log_depth.mean()
        assert np.allclose(a, b, atol=1e-6)
        assert abs(out.energies[-1] - ref.energies[-1]) <= 1e-6 * ref.energies[-1]


def test_torch_backend_with_data_terms_and_a_mask():
    depth, n = _plane()
    mask = np.ones((H, W), bool)
    mask[10:20, 30:34] = False
    problem = BiniProblem(n, mask, K)
    target = np.log(depth[mask]) + 0.01
    lam = np.full(problem.graph.n, 1e-3 * problem.scale)
    ref = solve_bini(problem, lam=lam, target=target, z0=target)
    for d in DEVICES:
        out = solve_bini(problem, lam=lam, target=target, z0=target, backend="torch", device=d)
        assert np.allclose(out.depth, ref.depth, rtol=1e-7)


def test_unknown_backend_and_unsupported_option_are_refused():
    depth, n = _plane()
    with pytest.raises(ValueError, match="backend"):
        bini(n, np.ones((H, W), bool), K, backend="jax")
    with pytest.raises(ValueError, match="adaptive"):
        bini(n, np.ones((H, W), bool), K, backend="torch", adaptive=10.0)


@pytest.mark.skipif(diligent_dir(required=False) is None, reason="shared DiLiGenT data not present")
def test_torch_backend_on_diligent_cow():
    ob = load_object("cow")
    ref = bini(ob.normal, ob.mask, ob.K, k=2.0)
    out = bini(ob.normal, ob.mask, ob.K, k=2.0, backend="torch", device=DEVICES[-1])
    assert abs(made(out.depth, ob.depth_gt, ob.mask) - made(ref.depth, ob.depth_gt, ob.mask)) < 1e-3
