"""What 4D Point-E trains on and is scored against: per clip, T world-frame point clouds back-projected
from the stored metric depth with the clip's K and poses, at T frames evenly spaced over frames 1..
(frame 0 is the given first frame), and the conditioning inputs (the first frame, the prompt's pooled
text embedding). Points are normalised by one centre and one scale over the training clouds."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from dataengine.api import InputError


def cloud_frames(clip_frames: int, frames: int) -> np.ndarray:
    """Indices of `frames` frames evenly spaced over 1 .. clip_frames - 1."""
    if clip_frames < 2:
        raise InputError(f"4D Point-E needs clips of at least 2 frames, got {clip_frames}")
    return np.unique(np.linspace(1, clip_frames - 1, frames).round().astype(int))


def world_clouds(depth: np.ndarray, K: np.ndarray, poses: np.ndarray, frames: np.ndarray) -> list[np.ndarray]:
    """World-frame points [N_t, 3] of the valid (depth > 0) pixels of each chosen frame."""
    from dataengine.api import geometry

    out = []
    for t in frames:
        ok = depth[t] > 0
        out.append(geometry.transform_points(poses[t], geometry.backproject(depth[t], K)[ok]).astype(np.float32))
    return out


def pooled_text(text_encoder, prompts: list[str]) -> torch.Tensor:
    """[B, D]: the mean of each prompt's token embeddings (padding is zero and not counted)."""
    tokens = text_encoder(prompts)
    count = (tokens.abs().sum(-1) > 0).sum(1, keepdim=True).clamp_min(1)
    return tokens.sum(1) / count


def first_image(rgb: torch.Tensor, size: int) -> torch.Tensor:
    """uint8 [T, 3, H, W] clip -> its first frame [3, size, size] in [-1, 1]."""
    img = rgb[:1].float() / 127.5 - 1
    return torch.nn.functional.interpolate(img, size=(size, size), mode="area")[0]


@dataclass
class ClipExample:
    key: str
    image: torch.Tensor          # [3, S, S]
    text: torch.Tensor           # [D]
    clouds: list                 # T arrays [N_t, 3] (world frame, metres)


def example_of(item: dict, text_encoder, frames: int, image_size: int) -> ClipExample:
    from world_model.common.text import prompt

    key = str(item["key"])
    if "depth" not in item or item.get("depth_kind", "metric") != "metric":
        raise InputError(f"sample {key}: 4D Point-E trains on metric depth (point clouds), the clip has "
                         f"{'no depth' if 'depth' not in item else item.get('depth_kind') + ' depth'}")
    depth = item["depth"][:, 0].numpy().astype(np.float64)
    idx = cloud_frames(depth.shape[0], frames)
    clouds = world_clouds(depth, item["K"].numpy().astype(np.float64),
                          item["T_world_cam"].numpy().astype(np.float64), idx)
    empty = [int(t) for t, c in zip(idx, clouds) if len(c) == 0]
    if empty:
        raise InputError(f"sample {key}: frame(s) {empty} have no valid depth (no points)")
    text = pooled_text(text_encoder, [prompt(item["instruction"], item["embodiment"])])[0]
    return ClipExample(key, first_image(item["rgb"], image_size), text, clouds)


@dataclass(frozen=True)
class Normaliser:
    centre: tuple[float, float, float]
    scale: float

    @classmethod
    def fit(cls, examples: list[ClipExample]) -> "Normaliser":
        pts = np.concatenate([c for e in examples for c in e.clouds])
        return cls(tuple(float(v) for v in pts.mean(0)), float(max(pts.std(), 1e-6)))

    def apply(self, pts):
        return (pts - np.asarray(self.centre, np.float32)) / self.scale

    def invert(self, pts):
        return pts * self.scale + np.asarray(self.centre, np.float32)


def sample_points(clouds: list[np.ndarray], n: int, rng: np.random.Generator) -> np.ndarray:
    """[T * n, 3]: n points drawn from each cloud (with replacement only where it has fewer)."""
    return np.concatenate([c[rng.choice(len(c), n, replace=len(c) < n)] for c in clouds])
