"""Sampling RGB-DN futures from a first frame and a prompt (DDIM, or DDPM for the paper objective),
with the release's two-scale classifier-free guidance:

    pred = uncond + s_text * (full - image_only) + s_image * (image_only - uncond)

where `full` sees the first frame and the text, `image_only` the first frame without text and
`uncond` neither. s_text = 7.5, s_image = 1.5 as released; s = 1 turns guidance off (one pass).
The same model, first frame, prompt and seed give the same video.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from . import batches
from .schedule import Schedule


@dataclass(frozen=True)
class Guidance:
    text: float = 7.5
    image: float = 1.5

    @property
    def off(self) -> bool:
        return self.text == 1.0 and self.image == 1.0


@torch.no_grad()
def sample(model, schedule: Schedule, first: torch.Tensor, frames: int, text: torch.Tensor,
           seed: int = 0, steps: int | None = None, guidance: Guidance = Guidance()) -> torch.Tensor:
    """first: [B, 1, 3C, h, w] first-frame latents (rgb | depth | normal); text: [B, L, D].
    Returns clean latents [B, frames, 3C, h, w] on first's device (the model's). The noise comes
    from a CPU generator, so a seed gives the same sample on every device (up to arithmetic)."""
    sched = schedule.scheduler()
    sched.set_timesteps(steps or schedule.sample_steps)
    gen = torch.Generator().manual_seed(seed)
    B, _, C3, h, w = first.shape
    dev = first.device
    cond = torch.zeros(B, frames, C3, h, w, device=dev)
    cond[:, :1] = first
    x = (torch.randn((B, frames, C3, h, w), generator=gen) * sched.init_noise_sigma).to(dev)
    for t in sched.timesteps:
        tt = torch.full((B,), int(t), dtype=torch.long, device=dev)
        pred = _guided(model, x, cond, text, tt, guidance)
        x = sched.step(pred, t, x, generator=gen).prev_sample
    return x + first if schedule.residual else x


def _guided(model, x, cond, text, t, g: Guidance) -> torch.Tensor:
    full = model(batches.model_input(x, cond), text, t)
    if g.off:
        return full
    no_text = torch.zeros_like(text)
    image_only = model(batches.model_input(x, cond), no_text, t)
    uncond = model(batches.model_input(x, torch.zeros_like(cond)), no_text, t)
    return uncond + g.text * (full - image_only) + g.image * (image_only - uncond)
