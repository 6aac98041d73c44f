"""Which frames of a clip `world-model reconstruct` solves: `--frames` or `--num-frames`.

Both are resolved here, per clip, against the clip's stored length (the loader reads whole clips),
so the two options follow one rule:
- `--frames A:B:S` (Python slice: stop exclusive, parts optional, e.g. `0:49:2`, `10:`, `::3`) or a
  list `0,5,10` (strictly increasing, each in [0, T));
- `--num-frames N`: N evenly spaced frames over the whole clip, rint(linspace(0, T - 1, N)) (the
  loader's rule); N larger than the clip is an error here (repeated frames add nothing to a
  reconstruction).
Stored flow is between consecutive frames: when the selection skips frames it no longer matches,
so it is dropped and DIS flow is computed between the selected frames (summary.json says `dis`).
"""

from __future__ import annotations

import numpy as np

PER_FRAME = ("rgb", "depth", "normal", "T_world_cam", "flow", "flow_backward", "valid")


def parse_frames(spec: str) -> slice | list[int]:
    """`A:B:S` -> slice, `0,5,10` (or one index) -> list; ValueError naming the problem."""
    text = spec.strip()
    try:
        if ":" in text:
            parts = text.split(":")
            if len(parts) > 3:
                raise ValueError
            vals = [int(p) if p.strip() else None for p in parts] + [None] * (3 - len(parts))
            if vals[2] is not None and vals[2] < 1:
                raise ValueError("the step must be at least 1")
            return slice(*vals)
        idx = [int(p) for p in text.split(",")]
    except ValueError as exc:
        why = f" ({exc})" if str(exc) and "invalid literal" not in str(exc) else ""
        raise ValueError(f"--frames {spec!r}: expected START:STOP[:STEP] or a list like 0,5,10{why}") from None
    if any(i < 0 for i in idx) or any(b <= a for a, b in zip(idx, idx[1:])):
        raise ValueError(f"--frames {spec!r}: indices must be non-negative and strictly increasing")
    return idx


def frame_indices(T: int, frames: slice | list[int] | None, num_frames: int | None, where: str) -> np.ndarray:
    """Indices into a clip of T frames; ValueError naming `where` when the selection does not fit."""
    if frames is not None and num_frames is not None:
        raise ValueError("give --frames or --num-frames, not both")
    if num_frames is not None:
        if not 1 <= num_frames <= T:
            raise ValueError(f"{where}: --num-frames {num_frames}, but the clip has {T} frames")
        return np.rint(np.linspace(0, T - 1, num_frames)).astype(np.int64)
    if frames is None:
        return np.arange(T, dtype=np.int64)
    if isinstance(frames, slice):
        idx = np.arange(T, dtype=np.int64)[frames]
    else:
        idx = np.asarray(frames, np.int64)
        if idx.size and idx[-1] >= T:
            raise ValueError(f"{where}: --frames asks for frame {int(idx[-1])}, but the clip has {T} "
                             f"frames (0..{T - 1})")
    if idx.size == 0:
        raise ValueError(f"{where}: --frames selects no frame of the clip's {T}")
    return idx


def select(job: dict, idx: np.ndarray) -> dict:
    """The job with its per-frame arrays cut to idx; stored flow dropped unless idx is consecutive."""
    T = job["depth"].shape[0]
    if len(idx) == T and np.array_equal(idx, np.arange(T)):
        return job
    out = dict(job)
    for name in PER_FRAME:
        if out.get(name) is not None:
            out[name] = out[name][idx]
    if np.any(np.diff(idx) != 1) and (job.get("flow") is not None or job.get("flow_backward") is not None):
        out["flow"] = out["flow_backward"] = None
        out["flow_note"] = "stored flow is between consecutive frames; DIS between the selected ones"
    return out
