"""Sampling a trained 4D Point-E run: T world-frame point clouds for a clip's first frame and prompt,
by DDIM (eta = 0) from seeded Gaussian noise, so one run, clip and seed give one sample."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from dataengine.api import InputError

from .clouds import Normaliser, cloud_frames, first_image, pooled_text
from .model import PointE4D, PointEConfig
from .schedule import SAMPLE_STEPS, sample_scheduler


class PointESampler:
    def __init__(self, run: Path):
        from dataengine.api import latest_checkpoint, load_checkpoint, read_config
        from world_model.common.text import MiniLMText

        from .run_config import expected_tensors, parse_pointe_config

        ckpt = latest_checkpoint(run)
        if ckpt is None:
            raise InputError(f"{run}: no 4D Point-E checkpoint (train one first: benchmarks/table2.py or "
                             "world_model.pointe.train.train_pointe)")
        config = read_config(ckpt)
        if "pointe" not in config:
            raise InputError(f"{ckpt}: not a 4D Point-E checkpoint (its config has no 'pointe' entry)")
        rc = parse_pointe_config(config, ckpt / "config.json")       # checked before anything is built
        self.train_config = config["pointe"]
        self.cfg = PointEConfig(**rc.pointe.model.model_dump())
        expected = expected_tensors(self.cfg, ckpt / "config.json")
        tensors, _, _ = load_checkpoint(ckpt, ("model",), {"model": expected})
        self.model = PointE4D(self.cfg)
        self.model.load_state_dict(tensors["model"])
        self.model.eval()
        n = config["normaliser"]
        self.norm = Normaliser(tuple(n["centre"]), float(n["scale"]))
        self.text = MiniLMText(32)
        self.checkpoint, self.parameters = ckpt, self.model.num_parameters()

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
