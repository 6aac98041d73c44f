"""LPIPS (torchmetrics, AlexNet) only where its weights are already on this machine: its linear
heads ship inside torchmetrics, its AlexNet backbone is torchvision's ImageNet file, which
torchvision reads from its cache (`torch.hub.get_dir()/checkpoints/alexnet-owt-7be5be79.pth`) and
would otherwise download. Without that file LPIPS is skipped and says why; nothing is downloaded.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

MIN_SIDE = 64


def backbone_file() -> Path | None:
    """Where torchvision keeps the AlexNet weights; None without torchvision (LPIPS needs it)."""
    try:
        from torchvision.models import AlexNet_Weights
    except ImportError:
        return None
    return Path(torch.hub.get_dir()) / "checkpoints" / Path(AlexNet_Weights.DEFAULT.url).name


class LocalLPIPS:
    def __init__(self):
        self.path = backbone_file()
        self.metric = None
        if self.path is not None and self.path.is_file():
            from torchmetrics.image.lpip import LearnedPerceptualImagePatchSimilarity

            self.metric = LearnedPerceptualImagePatchSimilarity(net_type="alex", normalize=True)

    @property
    def status(self) -> str:
        if self.path is None:
            return "skipped: torchvision (LPIPS's AlexNet) is not installed"
        if self.metric is None:
            return f"skipped: the AlexNet backbone {self.path} is not on this machine (nothing is downloaded)"
        return f"computed (torchmetrics, AlexNet from {self.path.name})"

    @torch.no_grad()
    def __call__(self, pred: np.ndarray, gt: np.ndarray) -> float:
        """Mean LPIPS over frames of uint8 [T, H, W, 3] videos; NaN when skipped."""
        if self.metric is None:
            return float("nan")
        p = torch.from_numpy(pred).permute(0, 3, 1, 2).float() / 255
        g = torch.from_numpy(gt).permute(0, 3, 1, 2).float() / 255
        if min(p.shape[-2:]) < MIN_SIDE:   # AlexNet's strides need a few tens of pixels
            scale = MIN_SIDE / min(p.shape[-2:])
            p, g = (torch.nn.functional.interpolate(x, scale_factor=scale, mode="bilinear") for x in (p, g))
        self.metric.reset()
        return float(self.metric(p, g))
