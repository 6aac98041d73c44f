"""Latent codecs: what the transformer's frames are made of.

`PixelUnshuffle(f)`: a parameter-free, exactly invertible codec for the CPU presets: each frame's
f x f pixel blocks become channels ([3, H, W] -> [3 f^2, H/f, W/f]); no temporal compression, so any
frame count round-trips. Chosen over a tiny trained VAE for the CPU presets because it costs
nothing, cannot lose detail that a small VAE would blur, and needs no training run of its own.
Its `depth_curve` k (0: linear, as released) bends the depth image before the latents
(modality_images.curve_depth_image: k = 9 is exactly inverse depth for a clip whose far end is
10x its near end), so that a prediction between two surfaces lands near the nearer one; decoding
bends it back, so everything after the codec sees the released linear depth image.

`SmallVAE` (small_vae.py): a small AutoencoderKL trained here (`world-model train-codec`), the CPU
presets' alternative to pixel unshuffle, loaded from its folder.

`CogVideoXVAE`: diffusers' AutoencoderKLCogVideoX from a local folder (frozen) for the full-size
presets: 8x spatial, 4x temporal compression, 16 latent channels. It round-trips only 8k+1 frames
(9, 17, ..., 49); other counts are refused, not silently padded.
"""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn.functional as F

from dataengine.api import InputError, check_folder


class PixelUnshuffle:
    def __init__(self, factor: int = 2, depth_curve: float = 0.0):
        if factor < 1 or not 0 <= depth_curve <= 1000:
            raise InputError(f"pixel-unshuffle codec: factor {factor} must be >= 1 and depth_curve "
                             f"{depth_curve} in [0, 1000]")
        self.factor, self.depth_curve = factor, float(depth_curve)
        self.channels = 3 * factor * factor

    def describe(self) -> dict:
        desc = {"name": "pixel_unshuffle", "factor": self.factor}
        if self.depth_curve:      # runs from before the curve describe themselves as they did
            desc["depth_curve"] = self.depth_curve
        return desc

    def check(self, frames: int, height: int, width: int) -> None:
        if height % self.factor or width % self.factor:
            raise InputError(f"pixel-unshuffle codec: {height}x{width} frames are not multiples of "
                             f"{self.factor}")

    def encode(self, video: torch.Tensor) -> torch.Tensor:
        """[B, T, 3, H, W] in [-1, 1] -> [B, T, 3 f^2, H/f, W/f]."""
        B, T = video.shape[:2]
        self.check(T, *video.shape[-2:])
        return F.pixel_unshuffle(video.flatten(0, 1), self.factor).unflatten(0, (B, T))

    def decode(self, latents: torch.Tensor) -> torch.Tensor:
        B, T = latents.shape[:2]
        return F.pixel_shuffle(latents.flatten(0, 1), self.factor).unflatten(0, (B, T))

    def latent_frames(self, frames: int) -> int:
        return frames


class CogVideoXVAE:
    """Frozen AutoencoderKLCogVideoX from a local diffusers folder (e.g. CogVideoX-5b-I2V/vae)."""
    depth_curve = 0.0             # the release's VAE latents hold the linear depth image

    def __init__(self, folder: str | Path, device="cpu", dtype=torch.float32):
        from diffusers import AutoencoderKLCogVideoX

        root = check_folder(folder, "CogVideoX VAE")
        self.folder = root
        self.vae = AutoencoderKLCogVideoX.from_pretrained(str(root), local_files_only=True,
                                                          torch_dtype=dtype).to(device)
        self.vae.requires_grad_(False).eval()
        self.scaling = float(self.vae.config.scaling_factor)
        self.channels = int(self.vae.config.latent_channels)
        self.temporal = int(getattr(self.vae.config, "temporal_compression_ratio", 4))

    def describe(self) -> dict:
        return {"name": "cogvideox_vae", "folder": str(self.folder)}

    def check(self, frames: int, height: int, width: int) -> None:
        if (frames - 1) % (2 * self.temporal) or height % 8 or width % 8:
            raise InputError(f"CogVideoX VAE: {frames} frames of {height}x{width}: only 8k+1 frames "
                             f"(9, 17, ..., 49) of sides divisible by 8 round-trip")

    @torch.no_grad()
    def encode(self, video: torch.Tensor) -> torch.Tensor:
        self.check(*video.shape[1:2], *video.shape[-2:])
        z = self.vae.encode(video.transpose(1, 2)).latent_dist.sample()
        return (z * self.scaling).transpose(1, 2)

    @torch.no_grad()
    def decode(self, latents: torch.Tensor) -> torch.Tensor:
        return self.vae.decode((latents / self.scaling).transpose(1, 2)).sample.transpose(1, 2)

    def latent_frames(self, frames: int) -> int:
        return (frames - 1) // self.temporal + 1


def make_codec(desc: dict):
    """A codec from its description (a run's checkpoint config)."""
    if desc.get("name") == "cogvideox_vae":
        return CogVideoXVAE(desc["folder"])
    if desc.get("name") == "small_vae":
        from .small_vae import SmallVAE

        codec = SmallVAE(desc["folder"])
        if "factor" in desc and int(desc["factor"]) != codec.factor:
            raise InputError(f"{desc['folder']}: the small VAE compresses {codec.factor}x, the run says "
                             f"{desc['factor']}x")
        return codec
    if desc.get("name") == "pixel_unshuffle":
        return PixelUnshuffle(int(desc.get("factor", 2)), float(desc.get("depth_curve", 0.0)))
    raise InputError(f"unknown codec {desc!r}")
