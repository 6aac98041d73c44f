"""Sampling RGB-DN futures from a first frame and a prompt, with classifier-free guidance
(guidance.py: the release's two scales, s_text = 7.5, s_image = 1.5; s = 1 turns it off). The same
model, first frame, prompt and seed give the same video.

The schedule (schedule.py) decides how: its objective's scheduler and steps (as released:
CogVideoX's DPM steps, each given the previous step's x0 estimate; the CPU presets: DDIM or DDPM),
its guidance rule and the "without text" embedding callers pass (`Schedule.unconditional_text`:
as released the text encoder's embedding of the empty prompt, else zeros, what the CPU presets'
text dropout fed).

Inpainting (`known=Known(...)`): parts of the clip held fixed while the rest is sampled, by
replacement (as RePaint / SDEdit-style conditioning does): before every step the known part of the
sample is overwritten with the known latents noised to that step's level (the scheduler's own
add_noise), so the rest is denoised against them; the result holds them exactly. Table 3 reads a
whole RGB video this way and samples its depth and normals (eval/video_to_4d.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from . import batches
from .guidance import Guidance
from .schedule import Schedule

__all__ = ["Guidance", "Known", "sample"]


@dataclass(frozen=True)
class Known:
    """Latents held fixed while sampling: `modalities` (of rgb, depth, normal) of `frames` (latent
    frames; default all) of `latents`, the clip's clean latents [B, F, 3C, h, w] (codec space)."""
    latents: torch.Tensor
    modalities: tuple[str, ...] = ("rgb",)
    frames: tuple[int, ...] | None = None

    def regions(self) -> list[tuple]:
        """The index of each known block of a [B, F, 3C, h, w] sample, in modality order."""
        C = self.latents.shape[2] // 3
        unknown = [m for m in self.modalities if m not in batches.MODALITIES]
        if unknown or not self.modalities:
            raise ValueError(f"known modalities {list(self.modalities)}: expected some of "
                             f"{', '.join(batches.MODALITIES)}")
        frames = slice(None) if self.frames is None else list(self.frames)
        return [(slice(None), frames, slice(k * C, (k + 1) * C))
                for k, m in enumerate(batches.MODALITIES) if m in self.modalities]


@torch.no_grad()
def sample(model, schedule: Schedule, first: torch.Tensor, frames: int, text: torch.Tensor,
           seed: int = 0, steps: int | None = None, guidance: Guidance | None = None,
           uncond_text: torch.Tensor | None = None, generator: torch.Generator | None = None,
           known: Known | None = None) -> torch.Tensor:
    """first: [B, 1, 3C, h, w] first-frame latents (rgb | depth | normal); text: [B, L, D];
    uncond_text: the "without text" embedding (default zeros; as released: the encoder's embedding
    of the empty prompt: `schedule.unconditional_text(encoder, B)`). Returns clean latents [B, frames, 3C, h, w] on
    first's device (the model's). The noise comes from a CPU generator (`generator`, else one
    seeded with `seed`), so a seed gives the same sample on every device (up to arithmetic).
    known: parts held fixed (inpainting, this module's docstring); `frames` must be its frames.
    guidance: None is the objective's default (`Schedule.default_guidance`)."""
    guidance = guidance or schedule.default_guidance
    sched = schedule.sampling_scheduler(steps)
    gen = generator if generator is not None else torch.Generator().manual_seed(seed)
    B, _, C3, h, w = first.shape
    dev = first.device
    cond = torch.zeros(B, frames, C3, h, w, device=dev, dtype=first.dtype)
    cond[:, :1] = first
    no_text = torch.zeros_like(text) if uncond_text is None else uncond_text.to(text)
    x = (torch.randn((B, frames, C3, h, w), generator=gen) * sched.init_noise_sigma).to(dev, first.dtype)
    held = None if known is None else _held(known, schedule, first, frames)
    old_x0 = None
    for i, t in enumerate(sched.timesteps):
        tt = torch.full((B,), int(t), dtype=torch.long, device=dev)
        if held is not None:
            _hold(x, held, sched, tt, gen)
        pred = schedule.guide(model, x, cond, text, no_text, tt, guidance).float()
        x, old_x0 = schedule.step(sched, pred, i, x, old_x0, gen)
        x = x.to(first.dtype)           # as the release: latents stay in the model's dtype
    if held is not None:
        _hold(x, held, sched, None, gen)
    return schedule.latents(x, first)


def _held(known: Known, schedule: Schedule, first: torch.Tensor, frames: int) -> list[tuple]:
    """(index, clean known block in the space the model denoises) for each known block."""
    z = known.latents.to(first.device, first.dtype)
    if z.shape[1] != frames or z.shape[0] != first.shape[0] or z.shape[2:] != first.shape[2:]:
        raise ValueError(f"known latents {tuple(z.shape)}: expected [{first.shape[0]}, {frames}, "
                         f"{', '.join(map(str, first.shape[2:]))}] (the sample's shape)")
    clean = schedule.clean(z, first)
    return [(idx, clean[idx]) for idx in known.regions()]


def _hold(x: torch.Tensor, held: list[tuple], sched, t: torch.Tensor | None, gen: torch.Generator) -> None:
    """Overwrite the known blocks of x in place: noised to step t's level, or clean (t None)."""
    for idx, clean in held:
        if t is None:
            x[idx] = clean
        else:
            noise = torch.randn(clean.shape, generator=gen).to(clean.device, clean.dtype)
            x[idx] = sched.add_noise(clean, noise, t)

