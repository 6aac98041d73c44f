"""Perspective bilateral normal integration on log-depth (after Cao et al., ECCV 2022), written from
the paper's equations.

For a pinhole camera (OpenCV axes) and a unit normal n facing the camera at pixel (u, v), the
log-depth z = log d of the surface satisfies

    s_u * dz/du = n_x,   s_v * dz/dv = n_y,   s_u = -f_x (n . r),  s_v = -f_y (n . r),

with r = ((u - c_x)/f_x, (v - c_y)/f_y, 1) the pixel's ray. (Multiply out and this is the paper's
n~_z dz/du + n_x = 0 with n~_z = n_x (u - c_u) + n_y (v - c_v) + n_z f, up to the axis convention.)
Every pixel gets four one-sided residuals, forward and backward in u and v, each using the pixel's
own normal; the bilateral weights w+ = sigmoid(k ((A- z)^2 - (A+ z)^2)), w- = 1 - w+ favour the side
without a depth jump, and iteratively reweighted least squares alternates weights and a linear solve.
Optional per-pixel data terms lambda_p (z_p - t_p)^2 pull log-depth towards targets (the prior /
regularisation / consistency terms of 4D reconstruction); they enter the normal matrix as a diagonal.

The normal term is weighted by s^2 ~ f^2 per pixel, i.e. it measures slope per unit of normalised
image coordinate, so a data weight lambda means the same thing at any image resolution.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.special import expit

from .amg import GridMultigrid, pcg
from .bini_result import BiniResult
from .grid import PixelGraph, build_graph, edge_divergence, laplacian


@dataclass
class _Axis:
    """Per-edge constants of one axis: edge (i, j), slope scales s and normal components g at both."""

    i: np.ndarray
    j: np.ndarray
    s_i: np.ndarray
    s_j: np.ndarray
    g_i: np.ndarray
    g_j: np.ndarray
    plus_only: np.ndarray       # [E] node i has no backward neighbour
    minus_only: np.ndarray      # [E] node j has no forward neighbour
    back_of_i: np.ndarray       # [E] edge index of i's backward edge (or 0 where plus_only)
    fwd_of_j: np.ndarray        # [E] edge index of j's forward edge (or 0 where minus_only)


def perspective_scales(normal: np.ndarray, K: np.ndarray, graph: PixelGraph):
    """(s_u, s_v, n_x, n_y) per unknown, from OpenCV camera-frame normals [H,W,3] facing the camera."""
    if normal.shape != graph.mask.shape + (3,) or K.shape != (3, 3):
        raise ValueError(f"normal must be [H,W,3] matching the mask and K [3,3], got "
                         f"{normal.shape}, {K.shape}")
    n = normal[graph.rows, graph.cols].astype(np.float64)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    n_dot_r = n[:, 0] * (graph.cols - cx) / fx + n[:, 1] * (graph.rows - cy) / fy + n[:, 2]
    return -fx * n_dot_r, -fy * n_dot_r, n[:, 0], n[:, 1]


def _axis(graph: PixelGraph, name: str, s: np.ndarray, g: np.ndarray) -> _Axis:
    i, j = graph.edges[name]
    n = graph.n
    fwd = np.full(n, -1, np.int64)   # edge index where the node is the edge's i (forward edge)
    back = np.full(n, -1, np.int64)  # edge index where the node is the edge's j (backward edge)
    fwd[i] = np.arange(i.size)
    back[j] = np.arange(j.size)
    return _Axis(i, j, s[i], s[j], g[i], g[j], back[i] < 0, fwd[j] < 0,
                 np.maximum(back[i], 0), np.maximum(fwd[j], 0))


def _weights(ax: _Axis, dz: np.ndarray, k: float) -> tuple[np.ndarray, np.ndarray]:
    """Forward weight of each edge's i and backward weight of each edge's j, from differences dz [E]."""
    # At node i the forward difference is this edge, the backward one is i's backward edge (and
    # symmetrically at j); both are scaled by the node's own s, as in A+ z and A- z.
    # A missing neighbour counts as a zero difference (as a zero row of the one-sided operator).
    a_plus = ax.s_i * dz
    a_minus_i = np.where(ax.plus_only, 0.0, ax.s_i * dz[ax.back_of_i])
    a_minus = ax.s_j * dz
    a_plus_j = np.where(ax.minus_only, 0.0, ax.s_j * dz[ax.fwd_of_j])
    w_plus = expit(k * (a_minus_i ** 2 - a_plus ** 2))
    w_minus = 1.0 - expit(k * (a_minus ** 2 - a_plus_j ** 2))
    return w_plus, w_minus


def _edge_terms(ax: _Axis, w_plus, w_minus):
    """Laplacian edge weight c_e and right-hand side flux h_e of the squared residuals on edge e."""
    c = w_plus * ax.s_i ** 2 + w_minus * ax.s_j ** 2
    h = w_plus * ax.s_i * ax.g_i + w_minus * ax.s_j * ax.g_j
    return c, h


def _energy(ax: _Axis, dz, w_plus, w_minus) -> float:
    return float(np.sum(w_plus * (ax.s_i * dz - ax.g_i) ** 2 + w_minus * (ax.s_j * dz - ax.g_j) ** 2))


class BiniProblem:
    """Everything about one frame that does not change across IRLS iterations (or across frames
    with the same mask and normals): graph, per-edge constants, optional data terms."""

    def __init__(self, normal: np.ndarray, mask: np.ndarray, K: np.ndarray,
                 graph: PixelGraph | None = None):
        self.graph = build_graph(mask) if graph is None else graph
        s_u, s_v, nx, ny = perspective_scales(normal, K, self.graph)
        self.axes = (_axis(self.graph, "u", s_u, nx), _axis(self.graph, "v", s_v, ny))
        # A relative diagonal shift keeps the system SPD when there is no data term (depth is then
        # only defined up to scale); it is ~1e-9 of a pixel's normal-term weight, far below any fit.
        self.scale = float(np.mean(s_u ** 2 + s_v ** 2))
        self.eps = 1e-9 * self.scale

    def weights(self, z: np.ndarray, k: float):
        return [_weights(ax, z[ax.j] - z[ax.i], k) for ax in self.axes]

    def energy(self, z, w, lam, target) -> float:
        e = sum(_energy(ax, z[ax.j] - z[ax.i], *wa) for ax, wa in zip(self.axes, w))
        return e + float(np.sum(lam * (z - target) ** 2))

    def system(self, w, lam, target):
        (cu, hu), (cv, hv) = (_edge_terms(ax, *wa) for ax, wa in zip(self.axes, w))
        A = laplacian(self.graph, cu, cv, lam + self.eps)
        b = edge_divergence(self.graph, hu, hv) + lam * target
        return A, b


def _data_terms(problem: BiniProblem, lam, target):
    n = problem.graph.n
    lam = np.zeros(n) if lam is None else np.broadcast_to(np.asarray(lam, np.float64), (n,))
    target = np.zeros(n) if target is None else np.asarray(target, np.float64)
    if target.shape != (n,):
        raise ValueError(f"target must have one value per unknown ({n}), got {target.shape}")
    return lam, target


def solve_bini(problem: BiniProblem, k: float = 2.0, z0: np.ndarray | None = None,
               lam=None, target=None, max_iter: int = 100, tol: float = 1e-4,
               cg_rtol: float = 1e-4, cg_maxiter: int = 200, prox: float = 1e-5,
               rebuild_after: int = 25, preconditioner: str = "multigrid",
               adaptive: float = 0.0, refresh: bool = True, backend: str = "numpy",
               device: str | None = None) -> BiniResult:
    """IRLS for the bilateral energy plus data terms lam * (z - target)^2, from log-depth z0.

    Stops when the relative energy change falls under tol (the reference's criterion). prox adds a
    proximal term prox * mean(s^2) * (z - z_previous)^2 from the second iteration on: it vanishes at
    a fixed point, but damps the drift of parts that the bilateral weights have nearly cut off (their
    offset is barely determined by the energy). With refresh, the multigrid hierarchy is refreshed
    with every iteration's matrix on the same aggregates (amg.GridMultigrid.refresh); it is rebuilt
    (re-aggregated) when a solve needed more than rebuild_after CG iterations. Without refresh the
    stale hierarchy is kept until then (still an SPD preconditioner). preconditioner="jacobi" is the
    plain baseline (see REFERENCE_SOLVER).
    adaptive > 0 loosens the inner tolerance to adaptive * (last relative energy change), clipped to
    [cg_rtol, 1e-2] (Eisenstat-Walker-like; off by default: on harvest, inexact solves at 1e-3 steer
    IRLS into a worse local minimum, 1.6 -> 2.2-2.9 mm).
    backend="torch" runs the same loop on torch tensors on `device` ("cpu", "cuda", ...; see
    bini_torch.py; adaptive is not supported there).
    """
    t0 = time.perf_counter()
    lam, target = _data_terms(problem, lam, target)
    if backend == "torch":
        if adaptive:
            raise ValueError("adaptive inner tolerances are not supported by the torch backend")
        from .bini_torch import solve_bini_torch
        return solve_bini_torch(problem, k, z0, lam, target, max_iter, tol, cg_rtol, cg_maxiter,
                                prox, rebuild_after, preconditioner, refresh, device)
    if backend != "numpy":
        raise ValueError(f"backend must be 'numpy' or 'torch', got {backend!r}")
    z = np.zeros(problem.graph.n) if z0 is None else np.asarray(z0, np.float64).copy()
    w = problem.weights(z, k)
    energies = [problem.energy(z, w, lam, target)]
    mg, cg_total, it = None, 0, 0
    for it in range(1, max_iter + 1):
        mu = prox * problem.scale if (it > 1 or z0 is not None) else 0.0
        A, b = problem.system(w, lam + mu, (lam * target + mu * z) / np.maximum(lam + mu, 1e-300))
        if preconditioner == "jacobi":
            mg = _jacobi(A)
        elif mg is None:
            mg = GridMultigrid(A, problem.graph.rows, problem.graph.cols)
        elif refresh:
            mg.refresh(A)     # same aggregates, this iteration's values (a few ms)
        if adaptive and len(energies) > 1:  # Eisenstat-Walker-like: loose while the energy moves
            rel = abs(energies[-2] - energies[-1]) / max(energies[-2], 1e-300)
            rtol_now = float(np.clip(adaptive * rel, cg_rtol, 1e-2))
        else:
            rtol_now = cg_rtol
        z, n_cg = pcg(A, b, z, mg, rtol=rtol_now, maxiter=cg_maxiter)
        cg_total += n_cg
        if n_cg > rebuild_after and preconditioner != "jacobi":
            mg = None
        w = problem.weights(z, k)
        energies.append(problem.energy(z, w, lam, target))
        if abs(energies[-2] - energies[-1]) <= tol * max(energies[-2], 1e-300):
            break
    depth = np.zeros(problem.graph.mask.shape)
    depth[problem.graph.rows, problem.graph.cols] = np.exp(z)
    return BiniResult(depth, z, it, cg_total, energies, time.perf_counter() - t0)


# The reference implementation's stopping behaviour (../shared/benchmarks/README.md, beside the
# clone): Jacobi-preconditioned CG to rtol 1e-3 of ||b||, warm-started from the previous IRLS
# iterate, no damping; IRLS stops at a relative energy change of 1e-4 or 100 iterations. Its
# inexact solves barely move the slowest modes (the offsets of parts the bilateral weights cut
# apart), which keep their values from the first, continuous solve: solve_bini(problem,
# **REFERENCE_SOLVER) reproduces the reference's figures to ~0.01 mm on 7 of 9 DiLiGenT objects,
# at Jacobi-CG cost (thousands of CG iterations per object).
REFERENCE_SOLVER = dict(preconditioner="jacobi", cg_rtol=1e-3, cg_maxiter=5000, prox=0.0)


def _jacobi(A):
    dinv = 1.0 / np.maximum(A.diagonal(), 1e-300)
    return lambda r: dinv * r


def bini(normal: np.ndarray, mask: np.ndarray, K: np.ndarray, k: float = 2.0, **kw) -> BiniResult:
    """Integrate OpenCV camera-frame normals [H,W,3] over mask [H,W] into depth (up to scale)."""
    return solve_bini(BiniProblem(normal, mask, K), k=k, **kw)
