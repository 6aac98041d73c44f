"""Dataset clips checked before a model is conditioned on them or scored against them.

- `check_finite(item)`: RGB, depth and normals finite (one +inf depth pixel poisons the per-clip
  depth normalisation and every metric after it).
- `check_not_padded(item, frames)`: the loader's `num_frames=N` repeats frames of a clip shorter
  than N; scoring a prediction against repeated frames (and copying the first frame onto them)
  gives numbers that look like results, so evaluation refuses such clips by name.
"""

from __future__ import annotations

import torch

from dataengine.errors import InputError

ARRAYS = ("rgb", "depth", "normal")


def check_finite(item: dict, where: str = "") -> None:
    for name in ARRAYS:
        value = item.get(name)
        if isinstance(value, torch.Tensor) and value.is_floating_point() and not bool(torch.isfinite(value).all()):
            bad = int((~torch.isfinite(value)).sum())
            raise InputError(f"{_where(item, where)}: {bad} non-finite {name} values (NaN or inf); "
                             f"expected finite {name} (0 marks invalid depth)")


def check_not_padded(item: dict, frames: int, where: str = "") -> None:
    index = item.get("frame_index")
    if index is None:
        return
    stored = int(torch.unique(torch.as_tensor(index)).numel())
    if stored < frames:
        raise InputError(f"{_where(item, where)}: {stored} distinct frames, the run needs {frames}: the loader "
                         f"would repeat frames to fill the clip and the scores would be of repeated frames; "
                         "evaluate clips of at least the run's frame count")


def check_clip(item: dict, frames: int, where: str = "") -> None:
    """Both checks: what evaluation asks of every clip it scores."""
    check_finite(item, where)
    check_not_padded(item, frames, where)


def _where(item: dict, where: str) -> str:
    key = f"clip {item.get('key')!r}"
    return f"{where}: {key}" if where else key
