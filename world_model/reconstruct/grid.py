"""The masked pixel grid as a graph, and vectorised assembly of weighted graph Laplacians on it.

Every least-squares problem of normal integration here is a sum of squared differences along grid
edges plus per-pixel data terms, so its normal matrix is a graph Laplacian plus a diagonal. Building
the CSR pattern once and only refilling its data array each iteration avoids sparse matrix products
(the cost that dominates a naive implementation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


@dataclass
class PixelGraph:
    """Unknowns are the mask's pixels in raster order; edges join 4-neighbours that are both set."""

    mask: np.ndarray            # [H,W] bool
    index: np.ndarray           # [H,W] int64, unknown number or -1
    rows: np.ndarray            # [N] pixel row of each unknown
    cols: np.ndarray            # [N] pixel column of each unknown
    edges: dict                 # axis name "u" / "v" -> (i, j) int arrays, j the +1 neighbour of i
    _perm: np.ndarray           # COO position of each CSR entry (fixed pattern)
    _pattern: sp.csr_matrix     # the CSR structure, data refilled by laplacian()

    @property
    def n(self) -> int:
        return int(self.rows.size)


def build_graph(mask: np.ndarray) -> PixelGraph:
    """PixelGraph of a boolean mask [H,W]."""
    if mask.ndim != 2:
        raise ValueError(f"mask must be [H,W], got shape {mask.shape}")
    mask = mask.astype(bool)
    index = np.full(mask.shape, -1, np.int64)
    rows, cols = np.nonzero(mask)
    index[rows, cols] = np.arange(rows.size)
    both_u = mask[:, :-1] & mask[:, 1:]
    both_v = mask[:-1, :] & mask[1:, :]
    edges = {"u": (index[:, :-1][both_u], index[:, 1:][both_u]),
             "v": (index[:-1, :][both_v], index[1:, :][both_v])}
    perm, pattern = _csr_pattern(rows.size, edges)
    return PixelGraph(mask, index, rows, cols, edges, perm, pattern)


def _csr_pattern(n: int, edges: dict) -> tuple[np.ndarray, sp.csr_matrix]:
    """CSR structure of [off-diagonals (i,j), (j,i) for every edge; diagonal], and the COO->CSR map."""
    ei = np.concatenate([edges["u"][0], edges["v"][0]])
    ej = np.concatenate([edges["u"][1], edges["v"][1]])
    diag = np.arange(n)
    r = np.concatenate([ei, ej, diag])
    c = np.concatenate([ej, ei, diag])
    # Entries are unique, so the conversion only sorts; coding data as COO positions records how.
    coded = sp.coo_matrix((np.arange(r.size, dtype=np.float64), (r, c)), shape=(n, n)).tocsr()
    perm = coded.data.astype(np.int64)
    coded.data = np.zeros_like(coded.data)
    return perm, coded


def laplacian(graph: PixelGraph, c_u: np.ndarray, c_v: np.ndarray, diag_extra: np.ndarray
              ) -> sp.csr_matrix:
    """L = sum_e c_e (e_i - e_j)(e_i - e_j)^T + diag(diag_extra), for edge weights c_u, c_v."""
    (iu, ju), (iv, jv) = graph.edges["u"], graph.edges["v"]
    if c_u.shape != iu.shape or c_v.shape != iv.shape or diag_extra.shape != (graph.n,):
        raise ValueError("edge weights or diagonal do not match the graph")
    n = graph.n
    c = np.concatenate([c_u, c_v])
    ei, ej = np.concatenate([iu, iv]), np.concatenate([ju, jv])
    diag = np.bincount(ei, c, n) + np.bincount(ej, c, n) + diag_extra
    coo_vals = np.concatenate([-c, -c, diag])
    L = graph._pattern.copy()
    L.data = coo_vals[graph._perm]
    return L


def edge_divergence(graph: PixelGraph, h_u: np.ndarray, h_v: np.ndarray) -> np.ndarray:
    """B^T h: for every edge (i, j) carrying h_e, add h_e at j and subtract it at i."""
    (iu, ju), (iv, jv) = graph.edges["u"], graph.edges["v"]
    n = graph.n
    return (np.bincount(ju, h_u, n) - np.bincount(iu, h_u, n)
            + np.bincount(jv, h_v, n) - np.bincount(iv, h_v, n))
