"""From loader items to the model's inputs: RGB, depth and normal images in [-1, 1], per-sample
modality masks, latents through the codec, the first-frame conditioning and the prompts.

Order of the model's latent channels per frame: [v_t, v_0, d_t, d_0, n_t, n_0] (model.py). The
first-frame conditioning follows CogVideoX-I2V: the first frame's latent, then zeros for the other
frames. Training augments it as the release does: pixel noise sigma = exp(N(-3, 0.5)) on the first
frame before encoding, and the whole conditioning dropped (zeroed) for 5 % of the samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from dataengine.api import InputError

from . import modality_images as M
from world_model.common.text import prompt

MODALITIES = ("rgb", "depth", "normal")


@dataclass
class Batch:
    z: torch.Tensor            # [B, F, 3C, h, w] clean latents (rgb | depth | normal)
    cond: torch.Tensor         # [B, F, 3C, h, w] first-frame conditioning (first frame, then 0)
    first: torch.Tensor        # [B, 1, 3C, h, w] the first frame's latents (for the residual)
    mask: torch.Tensor         # [B, 3] which modalities the sample has
    prompts: list[str]


def collate(items: list[dict], modalities=MODALITIES) -> dict:
    """Stack loader items whose stored modalities may differ (absent ones are zeros + mask 0).
    `modalities`: what the model takes (an RGB-only run: ("rgb",)); the others count as absent."""
    check_modalities(modalities)
    items = [{k: v for k, v in i.items() if k not in MODALITIES or k in modalities} for i in items]
    out = {"prompts": [prompt(i["instruction"], i["embodiment"]) for i in items],
           "depth_kind": [i.get("depth_kind") or "metric" for i in items], "key": [i["key"] for i in items]}
    rgb = torch.stack([i["rgb"] for i in items])
    B, T, _, H, W = rgb.shape
    out["rgb"] = rgb
    out["mask"] = torch.tensor([[1.0, "depth" in i, "normal" in i] for i in items])
    out["depth"] = torch.stack([i["depth"] if "depth" in i else torch.zeros(T, 1, H, W) for i in items])
    out["depth_valid"] = torch.stack([_depth_valid(i, T, H, W) for i in items])
    out["normal"] = torch.stack([i["normal"] if "normal" in i else torch.zeros(T, 3, H, W) for i in items])
    return out


def check_modalities(modalities) -> tuple[str, ...]:
    """A run's modalities: RGB and any of depth and normal, in the model's order."""
    if "rgb" not in modalities or not set(modalities) <= set(MODALITIES):
        raise InputError(f"modalities {list(modalities)}: expected rgb and any of depth, normal")
    return tuple(m for m in MODALITIES if m in modalities)


def bucket_batches(items, batch_size: int, modalities=MODALITIES):
    """Batches of `batch_size` items of one clip shape (frames, height, width): a mixture whose
    members have different sizes or frame counts trains on homogeneous batches. Items wait in their
    bucket; a bucket is emitted when full (leftovers at the end of an epoch are dropped, as
    drop_last drops a short last batch)."""
    from .clip_checks import warn_if_padded

    buckets: dict[tuple, list] = {}
    for item in items:
        warn_if_padded(item)          # the loader repeats frames of short clips: never in silence
        key = tuple(item["rgb"].shape)
        bucket = buckets.setdefault(key, [])
        bucket.append(item)
        if len(bucket) == batch_size:
            yield collate(bucket, modalities)
            buckets[key] = []


def _depth_valid(item: dict, T: int, H: int, W: int) -> torch.Tensor:
    if "depth" not in item:
        return torch.zeros(T, 1, H, W, dtype=torch.bool)
    if "depth_valid" in item:
        return item["depth_valid"].bool()
    return item["depth"] > 0


def images(batch: dict) -> torch.Tensor:
    """[B, T, 9, H, W]: RGB, depth and normal images in [-1, 1]."""
    depth = torch.cat([M.depth_to_image(batch["depth"][b:b + 1], batch["depth_valid"][b:b + 1], kind)
                       for b, kind in enumerate(batch["depth_kind"])])
    return torch.cat([M.rgb_to_image(batch["rgb"]), depth, M.normals_to_image(batch["normal"])], dim=2)


def encode(codec, imgs: torch.Tensor) -> torch.Tensor:
    """[B, T, 9, H, W] images -> [B, F, 3C, h, w] latents (each modality through the codec; depth
    bent by the codec's depth curve first)."""
    parts = [imgs[:, :, 3 * k:3 * k + 3] for k in range(3)]
    parts[1] = M.curve_depth_image(parts[1], codec.depth_curve)
    return torch.cat([codec.encode(part) for part in parts], dim=2)


def decode(codec, z: torch.Tensor) -> torch.Tensor:
    """encode's inverse: [B, F, 3C, h, w] latents -> [B, T, 9, H, W] images (linear depth)."""
    C = z.shape[2] // 3
    parts = [codec.decode(z[:, :, k * C:(k + 1) * C]) for k in range(3)]
    parts[1] = M.uncurve_depth_image(parts[1], codec.depth_curve)
    return torch.cat(parts, dim=2)


def make_batch(batch: dict, codec, gen: torch.Generator | None = None, augment: bool = False) -> Batch:
    imgs = images(batch)
    z = encode(codec, imgs)
    first_img = imgs[:, :1]
    if augment:   # the release's first-frame noise augmentation
        sigma = torch.exp(torch.randn(imgs.shape[0], 1, 1, 1, 1, generator=gen) * 0.5 - 3)
        first_img = first_img + sigma * torch.randn(first_img.shape, generator=gen)
    first = encode(codec, first_img)
    cond = torch.zeros_like(z)
    cond[:, :1] = first * channel_mask(batch["mask"], z.shape[2] // 3)   # absent modalities: zero
    if augment:
        keep = (torch.rand(z.shape[0], generator=gen) >= 0.05).float().view(-1, 1, 1, 1, 1)
        cond = cond * keep
    return Batch(z, cond, encode(codec, imgs[:, :1]), batch["mask"], batch["prompts"])


def channel_mask(mask: torch.Tensor, C: int) -> torch.Tensor:
    """[B, 3] modality mask -> [B, 1, 3C, 1, 1], to multiply latents with."""
    return mask.repeat_interleave(C, dim=1)[:, None, :, None, None]


def model_input(x_t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
    """Interleave noisy latents and conditioning per modality: [v_t, v_0, d_t, d_0, n_t, n_0]."""
    C = x_t.shape[2] // 3
    parts = []
    for k in range(3):
        parts += [x_t[:, :, k * C:(k + 1) * C], cond[:, :, k * C:(k + 1) * C]]
    return torch.cat(parts, dim=2)
