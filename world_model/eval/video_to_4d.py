"""The world model as a monocular-video-to-4D predictor (the paper's Table 3 use): given a clip's RGB
for every frame (and its first RGB-DN frame, the model's usual conditioning), sample depth and
normals for every frame.

How the image-to-video model is made to read a whole RGB video: the diffusion sampler's inpainting
(world_model/diffusion/sample.py, `Known`): the clip's RGB latents are held fixed at every step, so
depth and normals are denoised against the true video; the returned RGB is the given one. Nothing
is retrained; sampling (steps, guidance, the unconditional text) is the run's own, as for generate.
"""

from __future__ import annotations

import numpy as np
import torch

from world_model.diffusion import batches
from world_model.diffusion import modality_images as M
from world_model.diffusion.sample import Guidance, Known, sample
from world_model.diffusion.output_checks import check_sampled
from world_model.common.text import prompt
from world_model.text_input import check_text


@torch.no_grad()
def predict_geometry(model, schedule, codec, text_encoder, item: dict, seed: int = 0, steps: int | None = None,
                     guidance: Guidance | None = None) -> dict[str, np.ndarray]:
    """{"depth": relative [T, H, W] (0 = near), "normal": [T, H, W, 3] OpenCV} for a loader item."""
    b = batches.make_batch(batches.collate([item]), codec)
    words = [check_text(str(item[f]), f"clip {item.get('key')!r}: {f}") for f in ("instruction", "embodiment")]
    text = text_encoder([prompt(*words)])
    uncond = schedule.unconditional_text(text_encoder, 1)
    z = sample(model, schedule, b.cond[:, :1], b.z.shape[1], text, seed=seed, steps=steps, guidance=guidance,
               uncond_text=uncond, known=Known(b.z, ("rgb",)))
    video = batches.decode(codec, z)
    check_sampled(video[:, :, :3], item["rgb"][:1], f"clip {item.get('key')!r}, seed {seed}")
    return {"depth": M.image_to_relative_depth(video[:, :, 3:6])[0, :, 0].numpy().astype(np.float64),
            "normal": M.image_to_normals(video[:, :, 6:9])[0].permute(0, 2, 3, 1).numpy()}
