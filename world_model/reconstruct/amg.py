"""Aggregation multigrid on the pixel grid, used as a preconditioner for conjugate gradients.

Aggregates are the strongly connected parts of 2x2 pixel blocks (the grid gives the geometry; the
strength test keeps depth discontinuities apart); prolongators are piecewise constant, coarse
operators are Galerkin products P^T A P. Because P is 0/1, P^T A P is a sum of A's entries per pair of
aggregates: its pattern and an entry map are computed once, and refresh() recomputes every level for
new values of A (the next IRLS iterate, same pattern) with one bincount per level. A symmetric
V-cycle (damped Jacobi before and after, over-corrected coarse correction, a dense Cholesky solve at
the bottom) is an SPD preconditioner, so PCG stays valid even with aggregates chosen for an earlier
IRLS iterate: the solver keeps them and re-aggregates only when a solve gets slow.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components


@dataclass
class _Level:
    A: sp.csr_matrix
    dinv: np.ndarray            # omega / diag(A), the damped-Jacobi scaling
    P: sp.csr_matrix | None     # prolongator to this level from the next coarser one
    R: sp.csr_matrix | None     # P^T, stored to avoid transposing per cycle


def _aggregate(A: sp.csr_matrix, rows: np.ndarray, cols: np.ndarray, theta: float):
    """Aggregates: within each 2x2 block of grid nodes, the components joined by strong entries.

    An entry is strong when |a_ij| >= theta * sqrt(a_ii a_jj). Splitting blocks along weak entries
    keeps the two sides of a depth discontinuity (near-zero bilateral weight) in different
    aggregates, so the coarse levels do not try to move both sides together.
    Returns (aggregate id per node, block row and column per aggregate).
    """
    C = A.tocoo()
    br, bc = rows // 2, cols // 2
    d = np.abs(A.diagonal())
    r, c = C.row, C.col
    strong = ((r != c) & (br[r] == br[c]) & (bc[r] == bc[c])
              & (np.abs(C.data) >= theta * np.sqrt(d[r] * d[c])))
    n = A.shape[0]
    G = sp.csr_matrix((np.ones(int(strong.sum())), (r[strong], c[strong])), shape=(n, n))
    nc, agg = connected_components(G, directed=False)
    crow, ccol = np.zeros(nc, np.int64), np.zeros(nc, np.int64)
    crow[agg], ccol[agg] = br, bc
    return agg, crow, ccol


def _jacobi_scale(A: sp.csr_matrix, omega: float) -> np.ndarray:
    d = A.diagonal()
    return omega / np.where(d > 0, d, 1.0)


def _galerkin_map(A: sp.csr_matrix, agg: np.ndarray, nc: int):
    """Coarse pattern of P^T A P for the piecewise-constant prolongator of `agg`, and the map from
    each stored entry of A to its coarse entry: P^T A P = (sum of A's entries per aggregate pair),
    so later values need one bincount, not a sparse product (the pattern of A is fixed)."""
    rows = np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))
    key = agg[rows].astype(np.int64) * nc + agg[A.indices]
    ukey, inv = np.unique(key, return_inverse=True)
    Ac = sp.csr_matrix((np.zeros(ukey.size), (ukey // nc, ukey % nc)), shape=(nc, nc))
    # csr_matrix from COO sorts by (row, col) = by key: entry k of Ac.data is ukey[k]
    return Ac, inv.astype(np.int64)


class GridMultigrid:
    """V-cycle preconditioner for an SPD matrix A on grid nodes at (rows, cols).

    smooth_levels=0 (default): plain aggregation, whose coarse operators refresh() recomputes for
    new values of A in the same sparsity pattern with one bincount per level, keeping the
    aggregates. smooth_levels > 0 smooths the prolongators (fewer CG iterations per solve, but every
    new A needs a full rebuild: slower overall in IRLS). Plain aggregation under-corrects smooth
    errors; over_correction scales the coarse-grid correction (Blaheta's remedy; 1.4 was best of
    1.0-2.0 on DiLiGenT: 5-10 % fewer CG iterations). Values in (0, 2) keep the two-grid cycle convergent."""

    def __init__(self, A: sp.csr_matrix, rows: np.ndarray, cols: np.ndarray, coarsest: int = 300,
                 smooth_levels: int = 0, omega: float = 2.0 / 3.0, sweeps: int = 1,
                 theta: float = 0.05, max_levels: int | None = None, dtype=np.float32,
                 over_correction: float = 1.4):
        self.sweeps, self.omega, self.dtype, self.coarsest = sweeps, omega, dtype, coarsest
        self.over = dtype(over_correction)
        self.levels: list[_Level] = []
        self._maps: list[np.ndarray] | None = [] if smooth_levels == 0 else None
        A = A.tocsr()
        while A.shape[0] > coarsest and rows.size > 1 and (max_levels is None
                                                             or len(self.levels) < max_levels):
            agg, rows, cols = _aggregate(A, rows, cols, theta)
            nc = int(agg.max()) + 1
            if nc > 0.9 * A.shape[0]:  # barely coarsens (e.g. a one-pixel-wide mask): stop
                break
            P = sp.csr_matrix((np.ones(agg.size), (np.arange(agg.size), agg)), shape=(A.shape[0], nc))
            if len(self.levels) < smooth_levels:  # P <- (I - omega D^-1 A) P: smoothed aggregation
                P = (P - sp.diags(_jacobi_scale(A, omega)) @ (A @ P)).tocsr()
            R = P.T.tocsr()
            self.levels.append(_Level(A.astype(dtype), _jacobi_scale(A, omega).astype(dtype),
                                      P.astype(dtype), R.astype(dtype)))
            if self._maps is None:
                A = (R @ A @ P).tocsr()
            else:
                Ac, inv = _galerkin_map(A, agg, nc)
                Ac.data = np.bincount(inv, A.data, Ac.nnz)
                self._maps.append(inv)
                A = Ac
        self.levels.append(_Level(A.astype(dtype), _jacobi_scale(A, omega).astype(dtype), None, None))
        self._factor_bottom(A)

    def _factor_bottom(self, A: sp.csr_matrix) -> None:
        self._chol = None
        if A.shape[0] > 4 * self.coarsest:  # truncated hierarchy: the bottom is only smoothed
            return
        dense = A.toarray()
        # The bottom may be singular up to round-off (pure Laplacian): a relative shift keeps it SPD.
        dense[np.diag_indices_from(dense)] += 1e-10 * max(float(np.abs(dense).max()), 1e-300)
        self._chol = sla.cho_factor(dense, lower=True)

    @property
    def refreshable(self) -> bool:
        return self._maps is not None

    def refresh(self, A: sp.csr_matrix) -> None:
        """New values of the finest matrix, same sparsity pattern: recompute every level's operator
        and smoother on the same aggregates (a few ms, against ~10x that for a rebuild)."""
        if self._maps is None:
            raise ValueError("refresh() needs plain aggregation (smooth_levels=0)")
        first = self.levels[0].A
        if A.nnz != first.nnz or A.shape != first.shape:
            raise ValueError(f"refresh() needs the pattern the hierarchy was built on: "
                             f"got {A.shape} with {A.nnz} entries, built on {first.shape} with {first.nnz}")
        data = np.asarray(A.data, np.float64)
        for k, lev in enumerate(self.levels):
            lev.A.data[:] = data                     # cast to the cycle's dtype
            lev.dinv[:] = _jacobi_scale(lev.A, self.omega)
            if k < len(self._maps):
                data = np.bincount(self._maps[k], data, self.levels[k + 1].A.nnz)
        bottom = self.levels[-1].A
        self._factor_bottom(sp.csr_matrix((data, bottom.indices, bottom.indptr), shape=bottom.shape))

    def __call__(self, b: np.ndarray) -> np.ndarray:
        # The cycle runs in self.dtype (float32 by default: the matrix-vector products are memory
        # bound, and a preconditioner only needs to be approximate); CG itself stays in float64.
        return self._cycle(0, b.astype(self.dtype)).astype(b.dtype)

    def _cycle(self, k: int, b: np.ndarray) -> np.ndarray:
        lev = self.levels[k]
        if lev.P is None:
            if self._chol is None:
                x = lev.dinv * b
                for _ in range(2 * self.sweeps - 1):
                    x += lev.dinv * (b - lev.A @ x)
                return x
            return sla.cho_solve(self._chol, b.astype(np.float64)).astype(self.dtype)
        x = lev.dinv * b
        for _ in range(self.sweeps - 1):
            x += lev.dinv * (b - lev.A @ x)
        r = b - lev.A @ x
        x += self.over * (lev.P @ self._cycle(k + 1, lev.R @ r))
        for _ in range(self.sweeps):
            x += lev.dinv * (b - lev.A @ x)
        return x


def pcg(A: sp.csr_matrix, b: np.ndarray, x0: np.ndarray, M, rtol: float = 1e-3,
        maxiter: int = 200) -> tuple[np.ndarray, int]:
    """Preconditioned conjugate gradients from x0 until ||b - A x|| <= rtol ||b||. Returns (x, iters)."""
    x = x0.copy()
    r = b - A @ x
    target = rtol * np.linalg.norm(b)
    if np.linalg.norm(r) <= target:
        return x, 0
    z = M(r)
    p = z.copy()
    rz = r @ z
    for it in range(1, maxiter + 1):
        Ap = A @ p
        alpha = rz / (p @ Ap)
        x += alpha * p
        r -= alpha * Ap
        if np.linalg.norm(r) <= target:
            return x, it
        z = M(r)
        rz_new = r @ z
        p = z + (rz_new / rz) * p
        rz = rz_new
    return x, maxiter
