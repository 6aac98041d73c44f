"""A small trained VAE as a CPU preset's codec: diffusers' AutoencoderKL at a CPU size, trained here
on a dataset's frames and loaded from its folder like any diffusers model (local files only).

It stands where CogVideoX's VAE stands for the paper preset: one image autoencoder for the RGB,
depth and normal images alike (each a 3-channel image in [-1, 1], modality_images.py), frozen while
the world model trains on its latents. No temporal compression, so any frame count round-trips.
`world-model train-codec` trains and saves one; `world-model train --codec-folder DIR` trains a world
model on it. Encoding takes the latent distribution's mode (deterministic), times the folder's
`scaling_factor` (1 / the latents' std on the training frames, as Stable Diffusion's VAE does).
"""

from __future__ import annotations

import math
from pathlib import Path

import torch

from dataengine.api import InputError, check_folder

KL_WEIGHT = 1e-6            # the KL term only keeps the latents bounded; reconstruction is the job
CHUNK = 256                 # images per encoder/decoder call


def build_vae(factor: int = 4, channels: int = 12, width: int = 16):
    """An untrained AutoencoderKL: `factor` (a power of 2) spatial compression, `channels` latents."""
    from diffusers import AutoencoderKL

    if factor < 2 or factor & (factor - 1):
        raise InputError(f"small VAE: factor {factor} must be a power of 2 of at least 2")
    levels = int(math.log2(factor)) + 1
    widths = tuple(min(width * 2 ** i, 4 * width) for i in range(levels))
    return AutoencoderKL(in_channels=3, out_channels=3, latent_channels=channels,
                         down_block_types=("DownEncoderBlock2D",) * levels,
                         up_block_types=("UpDecoderBlock2D",) * levels, block_out_channels=widths,
                         layers_per_block=1, norm_num_groups=8, mid_block_add_attention=False)


class SmallVAE:
    """A trained small AutoencoderKL from a local folder (build_vae's, saved by train_small_vae)."""
    depth_curve = 0.0

    def __init__(self, folder: str | Path, device="cpu"):
        from diffusers import AutoencoderKL

        root = check_folder(folder, "small VAE")
        self.folder = root
        self.vae = AutoencoderKL.from_pretrained(str(root), local_files_only=True,
                                                 low_cpu_mem_usage=False).to(device)
        self.vae.requires_grad_(False).eval()
        self.scaling = float(self.vae.config.scaling_factor)
        self.channels = int(self.vae.config.latent_channels)
        self.factor = 2 ** (len(self.vae.config.block_out_channels) - 1)

    def describe(self) -> dict:
        return {"name": "small_vae", "folder": str(self.folder), "factor": self.factor}

    def check(self, frames: int, height: int, width: int) -> None:
        if height % self.factor or width % self.factor:
            raise InputError(f"small VAE {self.folder}: {height}x{width} frames are not multiples of {self.factor}")

    @torch.no_grad()
    def encode(self, video: torch.Tensor) -> torch.Tensor:
        """[B, T, 3, H, W] in [-1, 1] -> [B, T, C, H/f, W/f]."""
        self.check(video.shape[1], *video.shape[-2:])
        flat = video.flatten(0, 1).to(self.vae.dtype)
        z = torch.cat([self.vae.encode(part).latent_dist.mode() for part in flat.split(CHUNK)])
        return (z * self.scaling).unflatten(0, video.shape[:2])

    @torch.no_grad()
    def decode(self, latents: torch.Tensor) -> torch.Tensor:
        flat = latents.flatten(0, 1).to(self.vae.dtype) / self.scaling
        x = torch.cat([self.vae.decode(part).sample for part in flat.split(CHUNK)])
        return x.unflatten(0, latents.shape[:2])

    def latent_frames(self, frames: int) -> int:
        return frames
