"""Marigold depth and normals through `diffusers`, from a local pipeline folder, with the
temporal consistency the paper uses for real videos (Temporal-Consistent Marigold-LCM): every
frame starts from one shared noise latent blended with the previous frame's prediction latent
(latents = (1 - blend) * common_noise + blend * previous_latent; the diffusers video recipe uses
blend 0.1), so consecutive frames land on consistent solutions.

Depth is affine-invariant ([0, 1], 0 = near): additionally aligned frame to frame by scale and
shift and normalised over the clip, stored as depth kind "relative". Normals come out in the
OpenGL convention (x right, y up, z to the viewer) and are converted to OpenCV camera axes.
Weights folder: what `save_pretrained` writes (model_index.json, unet/, vae/, scheduler/,
text_encoder/, tokenizer/), e.g. `huggingface-cli download prs-eth/marigold-normals-lcm-v0-1
--local-dir /models/marigold-normals-lcm`.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from ..geometry import normals_from_opengl
from ..models.device import resolve_device
from ..models.weights import folder_identity
from .base import DepthResult, EstimatorParams, NormalResult
from .temporal import align_windows, normalise_clip
from .weights_check import check_weights

COMPONENTS = ("unet", "vae", "scheduler", "text_encoder", "tokenizer")


class _Marigold:
    class Params(EstimatorParams):
        weights: str = Field(description="local diffusers pipeline folder")
        device: str = Field("cpu", description="cpu, cuda, cuda:N or auto")
        num_inference_steps: int | None = Field(None, ge=1, description="None: the model's default")
        processing_resolution: int | None = Field(None, ge=8, description="None: the model's default")
        ensemble_size: int = Field(1, ge=1)
        batch_size: int = Field(1, ge=1)
        latent_blend: float = Field(0.1, ge=0, le=1, description="0: frames independent")
        seed: int = 0
        dtype: Literal["float32", "float16", "bfloat16"] = "float32"

    inputs = ("rgb",)
    cache_by_default = True
    runtime_params = ("device", "batch_size")
    name = "marigold"
    pipeline_class = ""

    def __init__(self, params):
        self.params = params
        self._pipe = self._identity = None

    def identity(self) -> dict:
        if self._identity is None:
            import diffusers

            self.check_ready()
            params = self.params.model_dump(mode="json")
            params.pop("weights")
            self._identity = {"name": self.name, "version": f"diffusers {diffusers.__version__}",
                              "weights": folder_identity(self.params.weights), "params": params}
        return self._identity

    def check_ready(self):
        """The pipeline folder, checked before any work (annotators/preflight.py)."""
        return check_weights(self.params.weights, self.name, ("model_index.json",), COMPONENTS)

    def _load(self):
        if self._pipe is None:
            import diffusers
            import torch

            folder = self.check_ready()
            self._device = resolve_device(self.params.device, self.name)
            self._dtype = getattr(torch, self.params.dtype)
            cls = getattr(diffusers, self.pipeline_class)
            pipe = cls.from_pretrained(folder, local_files_only=True, dtype=self._dtype)
            pipe.set_progress_bar_config(disable=True)
            self._pipe = pipe.to(self._device)
        return self._pipe

    def predict(self, frames: np.ndarray) -> np.ndarray:
        """[T,H,W,C] predictions, frame by frame with latent blending."""
        import torch
        from PIL import Image

        pipe = self._load()
        p = self.params
        generator = torch.Generator(device="cpu").manual_seed(p.seed)
        common, previous, out = None, None, []
        for array in frames:
            # PIL: the pipeline's input checks read a numpy array's shape as channels-first.
            frame = Image.fromarray(array)
            if common is None:
                shape = self._latent_shape(pipe, frame)
                common = torch.randn(shape, generator=generator).to(self._device, self._dtype)
            latents = common if previous is None else (1 - p.latent_blend) * common + p.latent_blend * previous
            res = pipe(frame, num_inference_steps=p.num_inference_steps, ensemble_size=p.ensemble_size,
                       processing_resolution=p.processing_resolution, match_input_resolution=True,
                       batch_size=p.batch_size, latents=latents, output_latent=True, output_type="np")
            previous = res.latent[:1] if p.ensemble_size == 1 else res.latent.mean(0, keepdim=True)
            previous = previous.repeat(p.ensemble_size, 1, 1, 1)
            out.append(np.asarray(res.prediction[0], np.float32))
        return np.stack(out)

    def _latent_shape(self, pipe, frame):
        res = self.params.processing_resolution or pipe.default_processing_resolution
        image, _, _ = pipe.image_processor.preprocess(frame, res, "bilinear", self._device, self._dtype)
        f = pipe.vae_scale_factor
        return (self.params.ensemble_size, pipe.vae.config.latent_channels, image.shape[2] // f,
                image.shape[3] // f)


class MarigoldDepth(_Marigold):
    name = "marigold_depth"
    pipeline_class = "MarigoldDepthPipeline"

    def estimate(self, clip) -> DepthResult:
        pred = self.predict(clip.rgb)[..., 0]
        pred = align_windows([(t, pred[t:t + 1]) for t in range(len(pred))], len(pred))
        return DepthResult(normalise_clip(pred), "relative")


class MarigoldNormals(_Marigold):
    name = "marigold_normals"
    pipeline_class = "MarigoldNormalsPipeline"

    def estimate(self, clip) -> NormalResult:
        n = normals_from_opengl(self.predict(clip.rgb))
        norm = np.linalg.norm(n, axis=-1, keepdims=True)
        valid = norm[..., 0] > 1e-6
        n = np.where(valid[..., None], n / np.maximum(norm, 1e-12), 0).astype(np.float32)
        # Face the camera (n . viewing ray < 0, contracts.md): flip any that do not.
        n[np.sum(n * _rays(clip.K, *n.shape[1:3])[None], axis=-1) > 0] *= -1
        return NormalResult(n, valid)


def _rays(K: np.ndarray, H: int, W: int) -> np.ndarray:
    from ..geometry import pixel_grid

    u, v = pixel_grid(H, W)
    return np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
