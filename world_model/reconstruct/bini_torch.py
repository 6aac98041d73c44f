"""The bilateral normal integration IRLS of bini.py on torch tensors: CPU or GPU, same algorithm.

`solve_bini(problem, backend="torch", device="cuda")` runs here. Everything per iteration stays on
the device: bilateral weights, the Laplacian's values in the fixed CSR pattern, the right-hand side,
PCG, and the multigrid V-cycle (piecewise-constant prolongation is a gather, restriction a bincount,
coarse operators are refreshed with the same entry maps as amg.GridMultigrid.refresh). Only
(re-)aggregation runs on the host, with amg.GridMultigrid itself, when a solve gets slow (every ~10
IRLS iterations); its aggregates are then copied to the device.

Results equal the NumPy backend's up to floating-point summation order (the tests compare them);
torch is imported lazily, so the NumPy path never needs it.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import scipy.sparse as sp

from .amg import GridMultigrid
from .bini_result import BiniResult

_AXIS_FIELDS = ("i", "j", "s_i", "s_j", "g_i", "g_j", "plus_only", "minus_only", "back_of_i",
                "fwd_of_j")


# CSR tensors are "beta" in torch 2.x; what is used here (construction, @ vector, to_dense) is stable.
warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta state")


def _csr(torch, indptr, indices, values, n):
    return torch.sparse_csr_tensor(indptr, indices, values, size=(n, n), check_invariants=False)


def _diag_positions(indptr: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Index of each row's diagonal entry in a CSR data array (every row has one here)."""
    rows = np.repeat(np.arange(indptr.size - 1), np.diff(indptr))
    pos = np.flatnonzero(rows == indices)
    if pos.size != indptr.size - 1:
        raise ValueError("every row of the matrix needs a stored diagonal entry")
    return pos


class TorchProblem:
    """A bini.BiniProblem's per-edge constants and CSR pattern as tensors on `device`."""

    def __init__(self, problem, device):
        import torch

        self.torch, self.device, self.n = torch, torch.device(device), problem.graph.n
        t = lambda a: torch.as_tensor(np.ascontiguousarray(a), device=self.device)  # noqa: E731
        self.axes = [{f: t(getattr(ax, f)) for f in _AXIS_FIELDS} for ax in problem.axes]
        g = problem.graph
        self.pattern = g._pattern                                  # host copy, for re-aggregation
        self.indptr = t(g._pattern.indptr.astype(np.int64))
        self.indices = t(g._pattern.indices.astype(np.int64))
        self.perm = t(g._perm)
        self.diag = t(_diag_positions(g._pattern.indptr, g._pattern.indices))
        self.scale, self.eps = problem.scale, problem.eps

    def weights(self, z, k: float):
        sig = self.torch.sigmoid
        out = []
        for ax in self.axes:
            dz = z[ax["j"]] - z[ax["i"]]
            a_plus, a_minus = ax["s_i"] * dz, ax["s_j"] * dz
            a_minus_i = self.torch.where(ax["plus_only"], 0.0, ax["s_i"] * dz[ax["back_of_i"]])
            a_plus_j = self.torch.where(ax["minus_only"], 0.0, ax["s_j"] * dz[ax["fwd_of_j"]])
            out.append((sig(k * (a_minus_i ** 2 - a_plus ** 2)),
                        1.0 - sig(k * (a_minus ** 2 - a_plus_j ** 2))))
        return out

    def energy(self, z, w, lam, target) -> float:
        e = lam.new_zeros(())
        for ax, (wp, wm) in zip(self.axes, w):
            dz = z[ax["j"]] - z[ax["i"]]
            e = e + (wp * (ax["s_i"] * dz - ax["g_i"]) ** 2).sum() \
                + (wm * (ax["s_j"] * dz - ax["g_j"]) ** 2).sum()
        return float(e + (lam * (z - target) ** 2).sum())

    def system(self, w, lam, target):
        """(CSR matrix, its values, right-hand side): the same normal equations as BiniProblem."""
        torch, n = self.torch, self.n
        c, h, ei, ej = [], [], [], []
        for ax, (wp, wm) in zip(self.axes, w):
            c.append(wp * ax["s_i"] ** 2 + wm * ax["s_j"] ** 2)
            h.append(wp * ax["s_i"] * ax["g_i"] + wm * ax["s_j"] * ax["g_j"])
            ei.append(ax["i"])
            ej.append(ax["j"])
        c, ei, ej = torch.cat(c), torch.cat(ei), torch.cat(ej)
        diag = torch.bincount(ei, c, n) + torch.bincount(ej, c, n) + lam + self.eps
        values = torch.cat([-c, -c, diag])[self.perm]
        b = lam * target
        for ax, hk in zip(self.axes, h):
            b = b + torch.bincount(ax["j"], hk, n) - torch.bincount(ax["i"], hk, n)
        return _csr(torch, self.indptr, self.indices, values, n), values, b


class TorchMultigrid:
    """amg.GridMultigrid (plain aggregation) mirrored on the device, refreshable the same way."""

    def __init__(self, mg: GridMultigrid, device):
        import torch

        if not mg.refreshable or mg.sweeps != 1:
            raise ValueError("the torch backend mirrors plain aggregation with one smoothing sweep")
        self.torch, self.device, self.omega = torch, torch.device(device), mg.omega
        self.over = float(mg.over)
        t = lambda a: torch.as_tensor(np.ascontiguousarray(a), device=self.device)  # noqa: E731
        self.levels = []
        for k, lev in enumerate(mg.levels):
            A = lev.A
            self.levels.append({
                "indptr": t(A.indptr.astype(np.int64)), "indices": t(A.indices.astype(np.int64)),
                "n": A.shape[0], "nnz": A.nnz, "diag": t(_diag_positions(A.indptr, A.indices)),
                "agg": t(lev.P.indices.astype(np.int64)) if lev.P is not None else None,
                "map": t(mg._maps[k]) if k < len(mg._maps) else None,
            })
        self.has_bottom_solve = mg._chol is not None

    def refresh(self, values) -> None:
        """Every level's operator and smoother from the finest matrix's values (float64)."""
        torch = self.torch
        data = values
        for idx, lev in enumerate(self.levels):
            lev["A"] = _csr(torch, lev["indptr"], lev["indices"], data.to(torch.float32), lev["n"])
            d = data[lev["diag"]]
            lev["dinv"] = (self.omega / torch.where(d > 0, d, torch.ones_like(d))).to(torch.float32)
            if lev["map"] is not None:
                data = torch.bincount(lev["map"], data, self.levels[idx + 1]["nnz"])
        bottom = self.levels[-1]
        self.chol = None
        if self.has_bottom_solve:
            dense = _csr(torch, bottom["indptr"], bottom["indices"], data, bottom["n"]).to_dense()
            dense.diagonal().add_(1e-10 * max(float(dense.abs().max()), 1e-300))
            self.chol = torch.linalg.cholesky(dense)

    def __call__(self, r):
        return self._cycle(0, r.to(self.torch.float32)).to(r.dtype)

    def _cycle(self, k: int, b):
        torch, lev = self.torch, self.levels[k]
        if lev["agg"] is None:
            if self.chol is not None:
                return torch.cholesky_solve(b.double()[:, None], self.chol)[:, 0].to(b.dtype)
            x = lev["dinv"] * b                      # truncated hierarchy: only smoothed
            x = x + lev["dinv"] * (b - lev["A"] @ x)
            return x
        x = lev["dinv"] * b
        r = b - lev["A"] @ x
        xc = self._cycle(k + 1, torch.bincount(lev["agg"], r, self.levels[k + 1]["n"]))
        x = x + self.over * xc[lev["agg"]]
        return x + lev["dinv"] * (b - lev["A"] @ x)


def _pcg(torch, A, b, x0, M, rtol: float, maxiter: int):
    """PCG exactly as amg.pcg, on tensors."""
    x = x0.clone()
    r = b - A @ x
    target = rtol * float(torch.linalg.vector_norm(b))
    if float(torch.linalg.vector_norm(r)) <= target:
        return x, 0
    z = M(r)
    p = z.clone()
    rz = torch.dot(r, z)
    for it in range(1, maxiter + 1):
        Ap = A @ p
        alpha = rz / torch.dot(p, Ap)
        x += alpha * p
        r -= alpha * Ap
        if float(torch.linalg.vector_norm(r)) <= target:
            return x, it
        z = M(r)
        rz_new = torch.dot(r, z)
        p = z + (rz_new / rz) * p
        rz = rz_new
    return x, maxiter


def _host_matrix(tp: TorchProblem, values) -> sp.csr_matrix:
    pat = tp.pattern
    return sp.csr_matrix((values.double().cpu().numpy(), pat.indices, pat.indptr), shape=pat.shape)


def solve_bini_torch(problem, k, z0, lam, target, max_iter, tol, cg_rtol, cg_maxiter, prox,
                     rebuild_after, preconditioner, refresh, device):
    """bini.solve_bini's loop on `device` (arguments as there, already validated)."""
    import torch


    t0 = time.perf_counter()
    tp = TorchProblem(problem, device or "cpu")
    f64 = dict(device=tp.device, dtype=torch.float64)
    lam_t, target_t = torch.tensor(np.asarray(lam), **f64), torch.tensor(np.asarray(target), **f64)
    z = torch.zeros(tp.n, **f64) if z0 is None else torch.as_tensor(np.asarray(z0, np.float64), **f64)
    w = tp.weights(z, k)
    energies = [tp.energy(z, w, lam_t, target_t)]
    mg, cg_total, it = None, 0, 0
    for it in range(1, max_iter + 1):
        mu = prox * tp.scale if (it > 1 or z0 is not None) else 0.0
        lam_it = lam_t + mu
        A, values, b = tp.system(w, lam_it, (lam_t * target_t + mu * z) / torch.clamp(lam_it, min=1e-300))
        if preconditioner == "jacobi":
            dinv = 1.0 / torch.clamp(values[tp.diag], min=1e-300)
            M = lambda r, dinv=dinv: dinv * r  # noqa: E731
        else:
            if mg is None:      # aggregate on the host, mirror on the device, set this iterate
                mg = TorchMultigrid(GridMultigrid(_host_matrix(tp, values), problem.graph.rows,
                                                  problem.graph.cols), tp.device)
                mg.refresh(values)
            elif refresh:
                mg.refresh(values)
            M = mg
        z, n_cg = _pcg(torch, A, b, z, M, cg_rtol, cg_maxiter)
        cg_total += n_cg
        if n_cg > rebuild_after and preconditioner != "jacobi":
            mg = None
        w = tp.weights(z, k)
        energies.append(tp.energy(z, w, lam_t, target_t))
        if abs(energies[-2] - energies[-1]) <= tol * max(energies[-2], 1e-300):
            break
    zz = z.cpu().numpy()
    depth = np.zeros(problem.graph.mask.shape)
    depth[problem.graph.rows, problem.graph.cols] = np.exp(zz)
    return BiniResult(depth, zz, it, cg_total, energies, time.perf_counter() - t0)
