"""Dataset clips checked before a model is conditioned on them or scored against them.

- `check_finite(item)`: RGB, depth and normals finite (one +inf depth pixel poisons the per-clip
  depth normalisation and every metric after it).
- `check_not_padded(item, frames)`: the loader's `num_frames=N` repeats frames of a clip shorter
  than N; scoring a prediction against repeated frames (and copying the first frame onto them)
  gives numbers that look like results, so evaluation refuses such clips by name.
- `warn_if_padded(item)`: training keeps such clips (a short demonstration still teaches) but
  warns, naming the clip.
"""

from __future__ import annotations

import warnings

import torch

from dataengine.api import InputError

ARRAYS = ("rgb", "depth", "normal")


def check_finite(item: dict, where: str = "") -> None:
    for name in ARRAYS:
        value = item.get(name)
        if isinstance(value, torch.Tensor) and value.is_floating_point() and not bool(torch.isfinite(value).all()):
            bad = int((~torch.isfinite(value)).sum())
            raise InputError(f"{_where(item, where)}: {bad} non-finite {name} values (NaN or inf); "
                             f"expected finite {name} (0 marks invalid depth)")


def check_not_padded(item: dict, frames: int, where: str = "") -> None:
    stored = distinct_frames(item)
    if stored is not None and stored < frames:
        raise InputError(f"{_where(item, where)}: {stored} distinct frames, the run needs {frames}: the loader "
                         f"would repeat frames to fill the clip and the scores would be of repeated frames; "
                         "evaluate clips of at least the run's frame count")


def distinct_frames(item: dict) -> int | None:
    """How many different stored frames the item holds (None: the loader did not say)."""
    index = item.get("frame_index")
    return None if index is None else int(torch.unique(torch.as_tensor(index)).numel())


def warn_if_padded(item: dict) -> None:
    """Training may learn from a short clip, but not in silence: one warning per clip (Python's
    warnings show an identical message once)."""
    stored, frames = distinct_frames(item), int(item["rgb"].shape[0])
    if stored is not None and stored < frames:
        warnings.warn(f"clip {item.get('key')!r}: {stored} distinct frames repeated to fill {frames} "
                      "(a clip shorter than the run's frame count)", RuntimeWarning, stacklevel=2)


def check_clip(item: dict, frames: int, where: str = "") -> None:
    """Both checks: what evaluation asks of every clip it scores."""
    check_finite(item, where)
    check_not_padded(item, frames, where)


def _where(item: dict, where: str) -> str:
    key = f"clip {item.get('key')!r}"
    return f"{where}: {key}" if where else key
