"""The value checks of a decoded sample that the loader and `dataengine verify` share, so that a
sample verify calls bad is never delivered by the loader (and the other way round).

Decoding (dataengine/format.py) already fixes every array's shape from the checked metadata; what
it cannot see are the values: a float32 depth member holding inf or NaN, metric depth below zero
(a quantised PNG with a hostile negative offset), normals that are not unit vectors, float32 flow
holding inf or NaN. The engine's
own writers never store those: invalid depth is 0 (metric) and invalid normals are zero vectors.
"""

from __future__ import annotations

import numpy as np

MIN_NORMAL = 0.5          # shorter decoded vectors are "no normal" (stored as zero vectors)
NORMAL_TOLERANCE = 1e-3   # 16-bit quantisation leaves unit normals within 2e-5 of length 1


def value_problems(dec: dict, where: str) -> list[str]:
    """One line per bad modality of a decoded sample (`decode_sample`'s output), naming `where`
    and the first bad frame; [] when every value follows the format."""
    problems = []
    if "depth" in dec:
        problem = depth_problem(dec["depth"], dec["meta"]["depth"]["kind"])
        if problem:
            problems.append(f"{where}: depth {problem}")
    if "normal" in dec:
        problem = normal_problem(dec["normal"])
        if problem:
            problems.append(f"{where}: normals {problem}")
    for name in ("flow", "flow_backward"):   # float32 .npy flow can hold what 16-bit PNGs cannot
        problem = flow_problem(dec[name]) if name in dec else None
        if problem:
            problems.append(f"{where}: {name} {problem}")
    return problems


def _first_frame(bad: np.ndarray) -> int:
    """Index of the first frame (axis 0) holding a True."""
    return int(np.flatnonzero(bad.reshape(len(bad), -1).any(axis=1))[0])


def flow_problem(flow: np.ndarray) -> str | None:
    if flow.size == 0 or (np.isfinite(flow.min()) and np.isfinite(flow.max())):
        return None
    bad = ~np.isfinite(flow)
    return f"has {int(bad.sum())} non-finite values (first in frame {_first_frame(bad)})"


def depth_problem(depth: np.ndarray, kind: str) -> str | None:
    """What is wrong with a [T, H, W] depth clip of this kind, or None. Non-finite values are bad
    for every kind; negative ones for metric depth (0 marks an invalid pixel, by contract)."""
    lo, hi = (float(depth.min()), float(depth.max())) if depth.size else (0.0, 0.0)
    if (lo >= 0 if kind == "metric" else lo > -np.inf) and hi < np.inf:   # NaN fails both
        return None                      # two reductions, no temporaries: the loader's fast path
    finite = np.isfinite(depth)
    bad = ~finite if kind != "metric" else ~finite | (depth < 0)
    frame = _first_frame(bad)
    what = "non-finite" if kind != "metric" else "non-finite or negative"
    return (f"has {int(bad.sum())} {what} values (first in frame {frame}); expected "
            f"{'metres >= 0, 0 where invalid' if kind == 'metric' else 'finite values'}")


def normal_problem(normal: np.ndarray) -> str | None:
    """What is wrong with [T, H, W, 3] normals, or None: every vector is unit length or a zero
    ("no normal") vector, NaN included as bad."""
    sq = np.einsum("...i,...i->...", normal, normal)   # squared length, no [T,H,W,3] temporary
    # on squared lengths (no square root); NaN compares False everywhere, so it is bad
    unit = (sq >= (1 - NORMAL_TOLERANCE) ** 2) & (sq <= (1 + NORMAL_TOLERANCE) ** 2)
    bad = ~(unit | (sq <= MIN_NORMAL ** 2))
    if not bad.any():
        return None
    frame = _first_frame(bad)
    return f"has {int(bad.sum())} vectors that are not unit length (first in frame {frame})"
