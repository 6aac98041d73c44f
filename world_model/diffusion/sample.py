"""Sampling RGB-DN futures from a first frame and a prompt, with the release's two-scale
classifier-free guidance:

    pred = uncond + s_text * (full - image_only) + s_image * (image_only - uncond)

where `full` sees the first frame and the text, `image_only` the first frame without text and
`uncond` neither. s_text = 7.5, s_image = 1.5 as released; s = 1 turns guidance off (one pass).
The same model, first frame, prompt and seed give the same video.

Two ways, chosen by the schedule (schedule.py):
- as released (`Schedule.as_released`, the "release" objective, the paper preset): point by point
  the loop of the release's `TesserActImageToDepthNormalVideoPipeline.__call__`: CogVideoX's DPM
  steps (each given the previous step's x0 estimate), "without text" is the text encoder's
  embedding of the empty prompt (`uncond_text`), the first latent frame takes the `full`
  prediction (it is not guided), a scale counts as on when above 1 and with one scale on the
  release's one-scale formulas apply;
- the CPU presets' (residual / paper objectives): DDIM or DDPM steps, "without text" is zeros
  (what their training's text dropout fed) and every frame is guided by the formula above.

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
from .schedule import Schedule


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


@dataclass(frozen=True)
class Guidance:
    text: float = 7.5
    image: float = 1.5

    @property
    def off(self) -> bool:
        return self.text == 1.0 and self.image == 1.0


@torch.no_grad()
def sample(model, schedule: Schedule, first: torch.Tensor, frames: int, text: torch.Tensor,
           seed: int = 0, steps: int | None = None, guidance: Guidance = Guidance(),
           uncond_text: torch.Tensor | None = None, generator: torch.Generator | None = None,
           known: Known | None = None) -> torch.Tensor:
    """first: [B, 1, 3C, h, w] first-frame latents (rgb | depth | normal); text: [B, L, D];
    uncond_text: the "without text" embedding (default zeros; as released: the encoder's embedding
    of the empty prompt, `text.unconditional`). Returns clean latents [B, frames, 3C, h, w] on
    first's device (the model's). The noise comes from a CPU generator (`generator`, else one
    seeded with `seed`), so a seed gives the same sample on every device (up to arithmetic).
    known: parts held fixed (inpainting, this module's docstring); `frames` must be its frames."""
    sched = schedule.scheduler(schedule.sampler)
    sched.set_timesteps(steps or schedule.sample_steps)
    gen = generator if generator is not None else torch.Generator().manual_seed(seed)
    B, _, C3, h, w = first.shape
    dev = first.device
    cond = torch.zeros(B, frames, C3, h, w, device=dev, dtype=first.dtype)
    cond[:, :1] = first
    no_text = torch.zeros_like(text) if uncond_text is None else uncond_text.to(text)
    guide = _guided_as_released if schedule.as_released else _guided
    x = (torch.randn((B, frames, C3, h, w), generator=gen) * sched.init_noise_sigma).to(dev, first.dtype)
    held = None if known is None else _held(known, schedule, first, frames)
    old_x0, timesteps = None, sched.timesteps
    for i, t in enumerate(timesteps):
        tt = torch.full((B,), int(t), dtype=torch.long, device=dev)
        if held is not None:
            _hold(x, held, sched, tt, gen)
        pred = guide(model, x, cond, text, no_text, tt, guidance).float()
        if schedule.sampler == "dpm":   # the release's call: (output, old x0, t, t before, sample)
            x, old_x0 = sched.step(pred, old_x0, t, timesteps[i - 1] if i > 0 else None, x, generator=gen,
                                   return_dict=False)
        else:
            x = sched.step(pred, t, x, generator=gen).prev_sample
        x = x.to(first.dtype)           # as the release: latents stay in the model's dtype
    if held is not None:
        _hold(x, held, sched, None, gen)
    return x + first if schedule.residual else x


def _held(known: Known, schedule: Schedule, first: torch.Tensor, frames: int) -> list[tuple]:
    """(index, clean known block in the space the model denoises) for each known block."""
    z = known.latents.to(first.device, first.dtype)
    if z.shape[1] != frames or z.shape[0] != first.shape[0] or z.shape[2:] != first.shape[2:]:
        raise ValueError(f"known latents {tuple(z.shape)}: expected [{first.shape[0]}, {frames}, "
                         f"{', '.join(map(str, first.shape[2:]))}] (the sample's shape)")
    clean = z - first if schedule.residual else z
    return [(idx, clean[idx]) for idx in known.regions()]


def _hold(x: torch.Tensor, held: list[tuple], sched, t: torch.Tensor | None, gen: torch.Generator) -> None:
    """Overwrite the known blocks of x in place: noised to step t's level, or clean (t None)."""
    for idx, clean in held:
        if t is None:
            x[idx] = clean
        else:
            noise = torch.randn(clean.shape, generator=gen).to(clean.device, clean.dtype)
            x[idx] = sched.add_noise(clean, noise, t)


def _guided(model, x, cond, text, no_text, t, g: Guidance) -> torch.Tensor:
    full = model(batches.model_input(x, cond), text, t)
    if g.off:
        return full
    image_only = model(batches.model_input(x, cond), no_text, t)
    uncond = model(batches.model_input(x, torch.zeros_like(cond)), no_text, t)
    return uncond + g.text * (full - image_only) + g.image * (image_only - uncond)


def _guided_as_released(model, x, cond, text, no_text, t, g: Guidance) -> torch.Tensor:
    """tesseract_pipeline.py's guidance: passes (empty prompt, image), (prompt, image) and (empty
    prompt, no image); the first latent frame keeps the (prompt, image) prediction."""
    text_on, image_on = g.text > 1.0, g.image > 1.0
    full = model(batches.model_input(x, cond), text, t)
    if not (text_on or image_on):
        return full
    image_only = model(batches.model_input(x, cond), no_text, t) if text_on else None
    uncond = model(batches.model_input(x, torch.zeros_like(cond)), no_text, t) if image_on else None
    if text_on and image_on:
        pred = uncond + g.text * (full - image_only) + g.image * (image_only - uncond)
    elif text_on:
        pred = image_only + g.text * (full - image_only)
    else:
        pred = uncond + g.image * (full - uncond)
    pred[:, 0] = full[:, 0]
    return pred
