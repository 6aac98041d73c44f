"""Per-modality statistics that merge exactly across tasks (counts, min/max, fixed-bin histograms).

Quantiles come from the merged histograms: metric depth uses log-spaced bins from 1 mm to 1 km
(relative resolution 1.4 %), other depth kinds 1,000 linear bins over [0, 1]; the manifest says so.
"""

from __future__ import annotations

from typing import Any

import numpy as np

METRIC_EDGES = np.geomspace(1e-3, 1e3, 1001)
UNIT_EDGES = np.linspace(0.0, 1.0, 1001)
QUANTILES = (0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99)


def _edges(kind: str) -> np.ndarray:
    return METRIC_EDGES if kind == "metric" else UNIT_EDGES


def depth_stats(depth: np.ndarray, valid: np.ndarray, kind: str) -> dict[str, Any]:
    vals = depth[valid & np.isfinite(depth)].astype(np.float64)
    hist = np.histogram(np.clip(vals, _edges(kind)[0], _edges(kind)[-1]), bins=_edges(kind))[0]
    return {"kind": kind, "count": int(vals.size), "invalid": int(depth.size - vals.size),
            "min": float(vals.min()) if vals.size else None,
            "max": float(vals.max()) if vals.size else None,
            "hist": {str(i): int(c) for i, c in enumerate(hist) if c}}


def depth_stats_from_levels(counts: np.ndarray, offset: float, step: float, kind: str) -> dict[str, Any]:
    """depth_stats of a clip stored as 16-bit levels (codecs.depth_levels): `counts[q]` pixels
    hold level q, i.e. depth offset + (q - 1) * step, q = 0 invalid. These are the stats of the
    depth the shards hold (within 0.05 mm of the source's), from 65,535 values instead of every
    pixel: a clip's histogram costs a pass over its levels, not a sort of its pixels."""
    levels = np.flatnonzero(counts[1:]) + 1
    n = counts[levels]
    values = offset + (levels - 1) * step
    edges = _edges(kind)
    # np.histogram's bins: [e_i, e_i+1), the last one closed; values outside go to the end bins.
    idx = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, len(edges) - 2)
    hist = np.zeros(len(edges) - 1, np.int64)
    np.add.at(hist, idx, n)
    return {"kind": kind, "count": int(n.sum()), "invalid": int(counts[0]),
            "min": float(values[0]) if levels.size else None,
            "max": float(values[-1]) if levels.size else None,
            "hist": {str(i): int(c) for i, c in enumerate(hist) if c}}


def merge_depth(a: dict | None, b: dict) -> dict:
    if a is None:
        return {**b, "hist": dict(b["hist"])}
    hist = dict(a["hist"])
    for k, c in b["hist"].items():
        hist[k] = hist.get(k, 0) + c
    pick = lambda f, x, y: y if x is None else x if y is None else f(x, y)  # noqa: E731
    return {"kind": a["kind"], "count": a["count"] + b["count"], "invalid": a["invalid"] + b["invalid"],
            "min": pick(min, a["min"], b["min"]), "max": pick(max, a["max"], b["max"]), "hist": hist}


def summarise_depth(s: dict) -> dict:
    """Manifest form: counts, min/max and quantiles (bin centres of the merged histogram)."""
    edges = _edges(s["kind"])
    counts = np.zeros(len(edges) - 1)
    for k, c in s["hist"].items():
        counts[int(k)] = c
    out = {k: s[k] for k in ("kind", "count", "invalid", "min", "max")}
    if counts.sum():
        cdf = np.cumsum(counts) / counts.sum()
        centres = np.sqrt(edges[:-1] * edges[1:]) if s["kind"] == "metric" else 0.5 * (edges[:-1] + edges[1:])
        out["quantiles"] = {str(q): float(centres[np.searchsorted(cdf, q)]) for q in QUANTILES}
        out["quantile_method"] = ("log-spaced histogram, 1000 bins 1e-3..1e3 m" if s["kind"] == "metric"
                                  else "linear histogram, 1000 bins 0..1")
    return out
