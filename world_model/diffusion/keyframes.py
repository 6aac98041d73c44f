"""Keyframe clips for a keyframe world model (`world-model train DATA --keyframes [N]`): each
training clip is the episode's first frame plus its keyframes, fitted to N frames (at most 13, the
paper's limit: "allowing the model to predict only the keyframes for each task. Our maximum frame
length is 13"), so the model learns to predict the states an inverse dynamics policy acts on.

Fitting an episode's M states (frame 0, then every keyframe) to N frames:
- M > N: N evenly spaced states, the first and the last always kept (np.linspace over 0..M-1,
  rounded: distinct because M > N), so a long task's plan skips intermediate keyframes;
- M < N: the M states, then the last one repeated (the scene at rest once the task is done), so
  every clip of a run has one length and batches stay homogeneous;
- M = N: as stored.
The loader reads the stored keyframes (`open_dataset(..., keyframes_only=True)`); a sample whose
keyframes do not start at frame 0 is refused, as the model is conditioned on the first frame.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import IterableDataset

from dataengine.api import InputError

KEYFRAME_LIMIT = 13          # the paper's maximum frame length of a keyframe sequence
NOT_PER_FRAME = ("K",)       # arrays of an item that do not follow the frame axis


def fit_indices(states: int, frames: int) -> np.ndarray:
    """Which of an episode's `states` (frame 0, then every keyframe) make a clip of `frames`."""
    if states < 1 or frames < 1:
        raise ValueError(f"fit_indices: {states} states to {frames} frames")
    if states >= frames:
        return np.rint(np.linspace(0, states - 1, frames)).astype(np.int64)
    return np.concatenate([np.arange(states), np.full(frames - states, states - 1)]).astype(np.int64)


def check_keyframe_count(frames: int, where: str = "--keyframes") -> int:
    if not (isinstance(frames, int) and 2 <= frames <= KEYFRAME_LIMIT):
        raise InputError(f"{where}: a keyframe clip has 2 to {KEYFRAME_LIMIT} frames (the first frame and "
                         f"the keyframes; the paper's limit is {KEYFRAME_LIMIT}), got {frames}")
    return frames


def fit_item(item: dict, frames: int) -> dict:
    """A loader item of the stored keyframes (`keyframes_only`) as a clip of `frames` frames:
    every per-frame array (leading axis = the item's frame count) re-indexed alike."""
    index = item["frame_index"]
    if len(index) == 0 or int(index[0]) != 0:
        raise InputError(f"{item['key']}: its keyframes start at frame {int(index[0]) if len(index) else None}, "
                         "not 0; a keyframe world model is conditioned on the first frame (store frame 0 as a "
                         "keyframe)")
    T, pick = len(index), torch.from_numpy(fit_indices(len(index), frames))
    out = dict(item)
    for name, value in item.items():
        if isinstance(value, torch.Tensor) and value.ndim >= 1 and value.shape[0] == T and name not in NOT_PER_FRAME:
            out[name] = value[pick]
    out["keyframes_stored"] = T
    return out


class KeyframeClips(IterableDataset):
    """A dataset (or mixture) opened with `keyframes_only=True`, its items fitted to `frames`."""

    def __init__(self, dataset, frames: int):
        self.dataset, self.frames = dataset, check_keyframe_count(frames)

    def set_epoch(self, epoch: int) -> None:
        self.dataset.set_epoch(epoch)

    def __iter__(self):
        for item in self.dataset:
            yield fit_item(item, self.frames)
