"""Classifier-free guidance with the release's two scales:

    pred = uncond + s_text * (full - image_only) + s_image * (image_only - uncond)

where `full` sees the first frame and the text, `image_only` the first frame without text and
`uncond` neither. s_text = 7.5, s_image = 1.5 as released; s = 1 turns guidance off (one pass).

Two rules; each objective names its own (schedule.py):
- `every_frame`: every frame is guided by the formula above (the CPU presets');
- `as_released`: point by point the release's `TesserActImageToDepthNormalVideoPipeline`: a scale
  counts as on when above 1, with one scale on the release's one-scale formulas apply, and the
  first (given) latent frame keeps the `full` prediction (it is not guided).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from . import batches


@dataclass(frozen=True)
class Guidance:
    text: float = 7.5
    image: float = 1.5

    @property
    def off(self) -> bool:
        return self.text == 1.0 and self.image == 1.0


def every_frame(model, x, cond, text, no_text, t, g: Guidance) -> torch.Tensor:
    full = model(batches.model_input(x, cond), text, t)
    if g.off:
        return full
    image_only = model(batches.model_input(x, cond), no_text, t)
    uncond = model(batches.model_input(x, torch.zeros_like(cond)), no_text, t)
    return uncond + g.text * (full - image_only) + g.image * (image_only - uncond)


def as_released(model, x, cond, text, no_text, t, g: Guidance) -> torch.Tensor:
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
