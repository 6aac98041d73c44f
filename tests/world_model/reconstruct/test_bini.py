"""Normal integration on analytic surfaces (always run) and on DiLiGenT (skipped without the data)."""

import numpy as np
import pytest

from dataengine.geometry import backproject, intrinsics_from_fov
from world_model.common.metrics import made, median_scale
from world_model.reconstruct.amg import GridMultigrid, pcg
from world_model.reconstruct.bini import BiniProblem, bini, solve_bini
from world_model.reconstruct.diligent import diligent_dir, load_object
from world_model.reconstruct.grid import build_graph, laplacian

H, W = 48, 64
K = intrinsics_from_fov(W, H, 50.0)


def _plane():
    """Tilted plane n . X = -1 (n facing the camera): depth z = -1 / (n . r)."""
    n = np.array([0.3, -0.2, -1.0])
    n /= np.linalg.norm(n)
    r = backproject(np.ones((H, W)), K)
    depth = -1.0 / (r @ n)
    return depth, np.broadcast_to(n, (H, W, 3)).copy()


def _sphere_on_wall():
    """A sphere in front of a fronto-parallel wall: a real depth discontinuity at its silhouette."""
    r = backproject(np.ones((H, W)), K)
    c, rad = np.array([0.0, 0.0, 2.0]), 0.5
    a = np.sum(r * r, -1)
    b = -2 * r @ c
    disc = b * b - 4 * a * (c @ c - rad * rad)
    t = np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
    wall = 3.0
    depth = np.minimum(t, wall)
    P = r * depth[..., None]
    n = np.where((t < wall)[..., None], (P - c) / rad, np.array([0.0, 0.0, -1.0]))
    return depth, n


def test_plane_recovered_up_to_scale():
    depth, n = _plane()
    res = bini(n, np.ones((H, W), bool), K)
    assert made(res.depth, depth) / depth.mean() < 1e-4


def test_sphere_in_front_of_wall_keeps_discontinuity():
    depth, n = _sphere_on_wall()
    res = bini(n, np.ones((H, W), bool), K, k=2.0)
    # Across a depth jump the normals say nothing about its size: each side is right up to its own
    # scale (an offset in log-depth). Check both sides' shapes separately.
    sphere = depth < 2.9
    for part in (sphere, ~sphere):
        s = median_scale(res.depth, depth, part)
        rel = np.abs(s * res.depth - depth)[part] / depth[part]
        assert np.median(rel) < 2e-3 and np.mean(rel < 0.01) > 0.85


def test_weak_prior_sets_the_jump():
    depth, n = _sphere_on_wall()
    rng = np.random.default_rng(1)
    noisy = depth * np.exp(rng.normal(0, 0.02, depth.shape))  # 2% multiplicative noise
    mask = np.ones((H, W), bool)
    problem = BiniProblem(n, mask, K)
    res = solve_bini(problem, lam=1e-2 * problem.scale, target=np.log(noisy[mask]))
    rel = np.abs(res.depth - depth) / depth
    # Grazing silhouette pixels (n . r ~ 0) carry little normal information and couple the two
    # sides weakly, so the jump is only as good as the prior's average: better than the input.
    assert np.median(rel) < 0.5 * np.median(np.abs(noisy - depth) / depth)


def test_prior_fixes_scale():
    depth, n = _plane()
    mask = np.ones((H, W), bool)
    problem = BiniProblem(n, mask, K)
    target = np.log(depth[mask] * 1.0)
    res = solve_bini(problem, lam=1.0, target=target)
    assert np.max(np.abs(res.depth - depth) / depth) < 1e-3


def test_jacobi_baseline_agrees_on_plane():
    depth, n = _plane()
    res = bini(n, np.ones((H, W), bool), K, preconditioner="jacobi", cg_rtol=1e-8, cg_maxiter=5000)
    assert made(res.depth, depth) / depth.mean() < 1e-4


def test_multigrid_solves_a_masked_laplacian():
    mask = np.ones((40, 50), bool)
    mask[10:30, 20:23] = False
    g = build_graph(mask)
    rng = np.random.default_rng(0)
    L = laplacian(g, rng.uniform(0.01, 1, g.edges["u"][0].size),
                  rng.uniform(0.01, 1, g.edges["v"][0].size), np.full(g.n, 1e-3))
    b = rng.normal(size=g.n)
    x, it = pcg(L, b, np.zeros(g.n), GridMultigrid(L, g.rows, g.cols), rtol=1e-8)
    assert np.linalg.norm(L @ x - b) <= 1e-8 * np.linalg.norm(b) and it < 60


def _random_laplacian(g, seed):
    rng = np.random.default_rng(seed)
    return laplacian(g, rng.uniform(0.01, 1, g.edges["u"][0].size),
                     rng.uniform(0.01, 1, g.edges["v"][0].size), np.full(g.n, 1e-3))


def test_multigrid_refresh_equals_galerkin_products_of_the_new_matrix():
    mask = np.ones((36, 44), bool)
    mask[5:25, 10:12] = False
    g = build_graph(mask)
    mg = GridMultigrid(_random_laplacian(g, 0), g.rows, g.cols, coarsest=20)
    assert len(mg.levels) >= 3
    L1 = _random_laplacian(g, 1)
    mg.refresh(L1)
    A = L1.astype(np.float64)
    for lev, nxt in zip(mg.levels[:-1], mg.levels[1:]):
        assert np.allclose(lev.A.toarray(), A.toarray(), rtol=1e-5, atol=1e-6)
        A = lev.R.astype(np.float64) @ A @ lev.P.astype(np.float64)   # the same aggregates
    assert np.allclose(mg.levels[-1].A.toarray(), A.toarray(), rtol=1e-5, atol=1e-6)
    b = np.random.default_rng(2).normal(size=g.n)
    x, it = pcg(L1, b, np.zeros(g.n), mg, rtol=1e-8)
    assert np.linalg.norm(L1 @ x - b) <= 1e-8 * np.linalg.norm(b) and it < 60


def test_multigrid_refresh_refuses_another_pattern():
    g = build_graph(np.ones((20, 20), bool))
    mg = GridMultigrid(_random_laplacian(g, 0), g.rows, g.cols, coarsest=10)
    other = build_graph(np.ones((20, 21), bool))
    with pytest.raises(ValueError, match="pattern"):
        mg.refresh(_random_laplacian(other, 0))


def test_shapes_are_checked():
    with pytest.raises(ValueError):
        bini(np.zeros((H, W, 2)), np.ones((H, W), bool), K)


@pytest.mark.skipif(diligent_dir(required=False) is None, reason="shared DiLiGenT data not present")
def test_diligent_cow_close_to_reference():
    ob = load_object("cow")
    res = bini(ob.normal, ob.mask, ob.K, k=2.0)
    assert made(res.depth, ob.depth_gt, ob.mask) < 0.1  # reference implementation: 0.058 mm
