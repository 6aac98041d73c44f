"""Sampling a trained 4D Point-E run: T world-frame point clouds for a clip's first frame and prompt,
by DDIM (eta = 0) from seeded Gaussian noise, so one run, clip and seed give one sample."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from .clouds import Normaliser, cloud_frames, first_image, pooled_text
from .model import PointE4D
from .schedule import SAMPLE_STEPS, sample_scheduler


class PointESampler:
    def __init__(self, run: Path):
        """RUN's newest checkpoint, opened as run_config.RUN_KIND (world_model/common/run_folder.py)."""
        from world_model.common.run_folder import open_run
        from world_model.common.text import MiniLMText

        from .run_config import RUN_KIND, model_config_of

        opened = open_run(run, RUN_KIND)
        self.train_config = opened.config["pointe"]
        self.cfg = model_config_of(opened.typed)
        self.model = PointE4D(self.cfg)
        self.model.load_state_dict(opened.tensors["model"])
        self.model.eval()
        n = opened.typed.normaliser
        self.norm = Normaliser(tuple(n.centre), float(n.scale))
        self.text = MiniLMText(32)
        self.checkpoint, self.parameters = opened.checkpoint, self.model.num_parameters()

    def frames(self, clip_frames: int) -> np.ndarray:
        return cloud_frames(clip_frames, self.cfg.frames)

    @torch.no_grad()
    def sample(self, item: dict, seed: int = 0, steps: int | None = None) -> list[np.ndarray]:
        """T clouds [n, 3] (world frame, metres) for a loader item's first frame and prompt."""
        from world_model.common.text import prompt

        img = first_image(item["rgb"], self.cfg.image_size)[None]
        text = pooled_text(self.text, [prompt(item["instruction"], item["embodiment"])])
        return self.sample_from(img, text, seed, steps)

    @torch.no_grad()
    def sample_from(self, img: torch.Tensor, text: torch.Tensor, seed: int = 0, steps: int | None = None):
        sched = sample_scheduler(steps or SAMPLE_STEPS)
        gen = torch.Generator().manual_seed(seed)
        cond = self.model.condition(img, text)
        x = torch.randn((1, self.cfg.frames * self.cfg.points, 3), generator=gen)
        for t in sched.timesteps:
            eps = self.model(x, torch.full((1,), int(t), dtype=torch.long), cond)
            x = sched.step(eps, t, x).prev_sample
        pts = self.norm.invert(x[0].numpy())
        return list(pts.reshape(self.cfg.frames, self.cfg.points, 3))
