"""Monocular depth through `transformers` (Depth Anything v1/v2 and other
AutoModelForDepthEstimation checkpoints), from a local weights folder, made temporally
consistent by aligning every frame's affine-invariant prediction to the previous one.

Relative checkpoints predict disparity-like values (larger = nearer): stored as depth kind
"disparity", normalised to [0, 1] over the clip with one affine map. Metric checkpoints
(config depth_estimation_type "metric") are stored as metric depth, unaligned.
Weights folder: what `save_pretrained` writes (config.json, model.safetensors,
preprocessor_config.json), e.g. `huggingface-cli download
depth-anything/Depth-Anything-V2-Small-hf --local-dir /models/da2-small`.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from ..models.device import resolve_device
from ..models.weights import folder_identity
from .base import DepthResult, EstimatorParams
from .temporal import align_windows, normalise_clip
from .weights_check import check_weights


class DepthAnything:
    class Params(EstimatorParams):
        weights: str = Field(description="local folder with config.json, weights, preprocessor")
        device: str = Field("cpu", description="cpu, cuda, cuda:N or auto")
        batch_size: int = Field(8, ge=1)
        temporal: Literal["align", "none"] = Field(
            "align", description="align each frame's scale/shift to the previous frame")

    inputs = ("rgb",)
    cache_by_default = True
    runtime_params = ("device", "batch_size")

    def __init__(self, params: "DepthAnything.Params"):
        self.params = params
        self._model = self._processor = self._identity = None

    def identity(self) -> dict:
        if self._identity is None:
            import transformers

            self.check_ready()
            params = self.params.model_dump(mode="json")
            params.pop("weights")
            self._identity = {"name": "depth_anything", "version": f"transformers {transformers.__version__}",
                              "weights": folder_identity(self.params.weights), "params": params}
        return self._identity

    def check_ready(self):
        """The weights folder, checked before any work (annotators/preflight.py)."""
        return check_weights(self.params.weights, "depth_anything", files=("preprocessor_config.json",))

    def _load(self):
        if self._model is None:
            from transformers import AutoImageProcessor, AutoModelForDepthEstimation

            folder = self.check_ready()
            self._device = resolve_device(self.params.device, "depth_anything")
            self._processor = AutoImageProcessor.from_pretrained(folder, local_files_only=True)
            model = AutoModelForDepthEstimation.from_pretrained(folder, local_files_only=True)
            self._model = model.to(self._device).eval()
        return self._model, self._processor

    def predict(self, frames: np.ndarray) -> np.ndarray:
        """[T,H,W] raw predictions at the frames' resolution."""
        import torch

        model, processor = self._load()
        T, H, W = frames.shape[:3]
        out = []
        for i in range(0, T, self.params.batch_size):
            batch = processor(images=list(frames[i:i + self.params.batch_size]), return_tensors="pt")
            with torch.no_grad():
                pred = model(pixel_values=batch["pixel_values"].to(self._device)).predicted_depth
            pred = torch.nn.functional.interpolate(pred[:, None].float(), size=(H, W), mode="bilinear",
                                                   align_corners=False)[:, 0]
            out.append(pred.cpu().numpy())
        return np.concatenate(out).astype(np.float32)

    def estimate(self, clip) -> DepthResult:
        pred = self.predict(clip.rgb)
        if getattr(self._model.config, "depth_estimation_type", "relative") == "metric":
            return DepthResult(np.maximum(pred, 0), "metric")
        if self.params.temporal == "align":
            pred = align_windows([(t, pred[t:t + 1]) for t in range(len(pred))], len(pred))
        return DepthResult(normalise_clip(pred), "disparity")
