"""The world model as a monocular-video-to-4D predictor (the paper's Table 3 use): given a clip's RGB
for every frame (and its first RGB-DN frame, the model's usual conditioning), sample depth and
normals for every frame.

How the image-to-video model is made to read a whole RGB video: inpainting by replacement (as
RePaint / SDEdit-style channel conditioning does). At every denoising step the RGB part of the
latent is overwritten with the known RGB latents noised to that step's level (the scheduler's own
add_noise), so depth and normals are denoised against the true video; the returned RGB is the
given one. Nothing is retrained; guidance is the model's two-scale classifier-free guidance.
"""

from __future__ import annotations

import numpy as np
import torch

from world_model.diffusion import batches
from world_model.diffusion import modalities as M
from world_model.diffusion.sample import Guidance
from world_model.diffusion.output_checks import check_sampled
from world_model.common.text import prompt
from world_model.text_input import check_text


@torch.no_grad()
def predict_geometry(model, schedule, codec, text_encoder, item: dict, seed: int = 0, steps: int | None = None,
                     guidance: Guidance = Guidance()) -> dict[str, np.ndarray]:
    """{"depth": relative [T, H, W] (0 = near), "normal": [T, H, W, 3] OpenCV} for a loader item."""
    b = batches.make_batch(batches.collate([item]), codec)
    words = [check_text(str(item[f]), f"clip {item.get('key')!r}: {f}") for f in ("instruction", "embodiment")]
    text = text_encoder([prompt(*words)])
    sched = schedule.scheduler()
    sched.set_timesteps(steps or schedule.sample_steps)
    gen = torch.Generator().manual_seed(seed)
    first = b.cond[:, :1]
    cond = torch.zeros_like(b.z)
    cond[:, :1] = first
    known = b.z - first if schedule.residual else b.z     # what the model denoises, in its own space
    C = b.z.shape[2] // 3
    x = torch.randn(b.z.shape, generator=gen) * sched.init_noise_sigma
    for t in sched.timesteps:
        noise = torch.randn(known[:, :, :C].shape, generator=gen)
        x[:, :, :C] = sched.add_noise(known[:, :, :C], noise, torch.tensor([int(t)]))
        pred = _guided(model, x, cond, text, torch.full((1,), int(t), dtype=torch.long), guidance)
        x = sched.step(pred, t, x, generator=gen).prev_sample
    x[:, :, :C] = known[:, :, :C]
    video = batches.decode(codec, x + first if schedule.residual else x)
    check_sampled(video[:, :, :3], item["rgb"][:1], f"clip {item.get('key')!r}, seed {seed}")
    return {"depth": M.image_to_relative_depth(video[:, :, 3:6])[0, :, 0].numpy().astype(np.float64),
            "normal": M.image_to_normals(video[:, :, 6:9])[0].permute(0, 2, 3, 1).numpy()}


def _guided(model, x, cond, text, t, g: Guidance) -> torch.Tensor:
    """The release's guidance: uncond + s_text (full - image_only) + s_image (image_only - uncond)."""
    full = model(batches.model_input(x, cond), text, t)
    if g.off:
        return full
    no_text = torch.zeros_like(text)
    image_only = model(batches.model_input(x, cond), no_text, t)
    uncond = model(batches.model_input(x, torch.zeros_like(cond)), no_text, t)
    return uncond + g.text * (full - image_only) + g.image * (image_only - uncond)
