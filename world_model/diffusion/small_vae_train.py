"""`world-model train-codec DATA --out DIR --max-steps N`: train a small VAE (small_vae.py) on the
train split's frames, RGB, depth and normal images mixed in one stream, and save it as a diffusers
folder. The loss is L1 reconstruction plus a tiny KL term; after training, the latents' std on
training frames sets `scaling_factor`, and the reconstruction PSNR per modality on the val split
(or the train split where there is none) goes to `train_codec.json` beside the weights. The folder
appears under its final name only once it is whole.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import torch

from dataengine.api import InputError

from . import batches
from .small_vae import KL_WEIGHT, SmallVAE, build_vae

MODALITY_IMAGES = ("rgb", "depth", "normal")


def frame_images(data, split: str, size: tuple[int, int], frames: int, seed: int, shuffle: bool):
    """[N, 3, H, W] tensors: every clip's frames as RGB, depth and normal images (present ones only)."""
    from torch.utils.data import DataLoader

    from dataengine import open_dataset

    ds = open_dataset(data, split=split, modalities=list(MODALITY_IMAGES), num_frames=frames, resize=size,
                      shuffle=shuffle, seed=seed, rank=0, world_size=1)
    for batch in batches.bucket_batches(DataLoader(ds, batch_size=None), 4, MODALITY_IMAGES):
        imgs = batches.images(batch)                                   # [B, T, 9, H, W]
        for k, name in enumerate(MODALITY_IMAGES):
            present = batch["mask"][:, k] > 0
            part = imgs[present, :, 3 * k:3 * k + 3].flatten(0, 1)
            if len(part):
                yield name, part


def _training_stream(data, size, frames, seed, batch_images, gen):
    """Batches of `batch_images` images drawn from a pool of shuffled clips, epoch after epoch."""
    pool, epoch = [], 0
    while True:
        n = 0
        for _, part in frame_images(data, "train", size, frames, seed + epoch, shuffle=True):
            pool.append(part)
            n += 1
            if sum(len(p) for p in pool) >= 4 * batch_images:
                images = torch.cat(pool)
                order = torch.randperm(len(images), generator=gen)
                yield images[order[:batch_images]]
                pool = [images[order[batch_images:]]]
        if n == 0:
            raise InputError(f"{data}: no clips with RGB, depth or normals in the train split")
        epoch += 1


def train_small_vae(data, out: Path, max_steps: int, *, factor: int = 4, channels: int = 12, height: int = 32,
                    width: int = 32, frames: int = 9, batch_images: int = 32, lr: float = 1e-3, seed: int = 0,
                    max_seconds: float | None = None, progress: bool = True) -> dict:
    """Train, calibrate, score and save; returns the report written to train_codec.json."""
    from tqdm import tqdm

    out = Path(out)
    if out.exists():
        raise InputError(f"{out} exists: a trained codec folder is never overwritten; choose another --out")
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    vae = build_vae(factor, channels)
    opt = torch.optim.AdamW(vae.parameters(), lr=lr, weight_decay=0.0)
    stream = _training_stream(data, (height, width), frames, seed, batch_images, gen)
    t0, losses = time.time(), []
    bar = tqdm(total=max_steps, unit="step", desc="train-codec", disable=not progress)
    for step in range(max_steps):
        x = next(stream)
        post = vae.encode(x).latent_dist
        rec = vae.decode(post.sample(generator=gen)).sample
        loss = (rec - x).abs().mean() + KL_WEIGHT * post.kl().mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(float(loss))
        bar.update(1)
        bar.set_postfix(loss=f"{losses[-1]:.4f}")
        if max_seconds is not None and time.time() - t0 > max_seconds:
            break
    bar.close()
    vae.eval()
    vae.register_to_config(scaling_factor=_scaling(vae, next(stream)))
    report = {"data": str(data), "factor": factor, "channels": channels, "size": [height, width],
              "steps": len(losses), "seconds": round(time.time() - t0, 1),
              "loss_last_50": sum(losses[-50:]) / len(losses[-50:]),
              "scaling_factor": float(vae.config.scaling_factor)}
    _save(vae, out, report)
    report["reconstruction_psnr_db"] = reconstruction_psnr(SmallVAE(out), data, (height, width), frames)
    (out / "train_codec.json").write_text(json.dumps(report, indent=1) + "\n")
    return report


@torch.no_grad()
def _scaling(vae, x: torch.Tensor) -> float:
    std = float(vae.encode(x).latent_dist.mode().std())
    if not std > 0 or std != std:
        raise InputError(f"small VAE: its latents have std {std} on training frames; training diverged")
    return 1.0 / std


def _save(vae, out: Path, report: dict) -> None:
    part = out.with_name(out.name + f".partial-{os.getpid()}")
    shutil.rmtree(part, ignore_errors=True)
    vae.save_pretrained(str(part))
    (part / "train_codec.json").write_text(json.dumps(report, indent=1) + "\n")
    os.replace(part, out)


def reconstruction_psnr(codec: SmallVAE, data, size, frames: int, clips: int = 32) -> dict[str, float]:
    """PSNR (dB, images in [-1, 1] as 2-unit range) of encode -> decode per modality on held-out frames."""
    from dataengine import open_dataset

    split = "val" if _has_split(open_dataset, data, "val") else "train"
    err = {m: [] for m in MODALITY_IMAGES}
    seen = 0
    for name, part in frame_images(data, split, size, frames, 0, shuffle=False):
        rec = codec.decode(codec.encode(part[None]))[0].clamp(-1, 1)
        err[name].append(((rec - part) ** 2).mean().item())
        seen += name == "rgb"
        if seen >= clips:
            break
    return {m: round(10 * torch.log10(torch.tensor(4.0 / (sum(e) / len(e)))).item(), 2)
            for m, e in err.items() if e}


def _has_split(open_dataset, data, split: str) -> bool:
    try:
        return len(open_dataset(data, split=split)) > 0
    except (ValueError, InputError, TypeError):
        return False


def add_arguments(p) -> None:
    p.add_argument("data", help="dataset folder, manifest or shard(s): its train split's frames")
    p.add_argument("--out", required=True, type=Path, help="the codec folder to write (must not exist)")
    p.add_argument("--max-steps", type=int, required=True, help="optimizer steps of batch-images images")
    p.add_argument("--minutes", type=float, help="also stop after this many minutes")
    p.add_argument("--factor", type=int, default=4, help="spatial compression, a power of 2 (default 4)")
    p.add_argument("--channels", type=int, default=12, help="latent channels (default 12)")
    p.add_argument("--size", default="32x32", help="HxW the frames are resized to (default: the tiny preset's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    if args.max_steps < 1:
        raise InputError(f"--max-steps must be at least 1, got {args.max_steps}")
    if not 1 <= args.channels <= 64:
        raise InputError(f"--channels must be in 1..64, got {args.channels}")
    parts = args.size.lower().split("x")
    if len(parts) != 2 or not all(p.isdigit() and int(p) > 0 for p in parts):
        raise InputError(f"--size {args.size!r}: expected HxW, e.g. 32x32")
    h, w = map(int, parts)
    if h % args.factor or w % args.factor:
        raise InputError(f"--size {args.size}: not a multiple of --factor {args.factor}")
    report = train_small_vae(args.data, args.out, args.max_steps, factor=args.factor, channels=args.channels,
                             height=h, width=w, seed=args.seed, progress=not args.quiet,
                             max_seconds=args.minutes * 60 if args.minutes else None)
    print(f"trained a small VAE ({report['steps']} steps, reconstruction PSNR "
          + ", ".join(f"{m} {v} dB" for m, v in report["reconstruction_psnr_db"].items())
          + f"); codec in {args.out}")
    return 0
