"""Sampled videos are checked before anything is written: a run with non-finite weights (or a
diverged sampler) otherwise decodes NaN to all-black RGB and zero depth, which the writers store
as a valid dataset. A video that is not finite is refused by name (exit 2: the run folder is the
bad input); so is one whose every pixel is the same value in every frame and channel while the
first frame given was not constant (nothing a trained model makes: decidable, and a sign of
saturated or zeroed weights)."""

from __future__ import annotations

import torch

from dataengine.api import InputError


def check_sampled(video: torch.Tensor, first: torch.Tensor, where: str) -> None:
    """`video` [F, C, H, W] (or with a batch axis) as decoded; `first` the conditioning frame in
    the same value range. Raises InputError naming `where` (the run and checkpoint)."""
    finite = torch.isfinite(video)
    if not bool(finite.all()):
        bad = int((~finite).sum())
        raise InputError(f"{where}: the sampled video has {bad} non-finite values of {video.numel()} "
                         "(weights that overflow, or NaN/inf in the checkpoint?); nothing written")
    if _constant(video) and not _constant(first):
        raise InputError(f"{where}: the sampled video is one constant value ({float(video.flatten()[0]):.4g}) "
                         "from a first frame that is not: degenerate weights?; nothing written")


def _constant(t: torch.Tensor) -> bool:
    return t.numel() > 0 and bool((t == t.flatten()[0]).all())
