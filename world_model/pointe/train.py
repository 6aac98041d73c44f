"""Training 4D Point-E: epsilon-prediction MSE on the normalised points of T clouds per clip, the
timestep uniform over the cosine schedule's 1,000 steps, AdamW with linear warm-up and gradient
clipping. Each step draws `batch_size` training clips and n fresh points per cloud (the stored
clouds hold every valid pixel; redrawing them is the augmentation). Deterministic per seed. The run
folder holds a checkpoint (dataengine.models.checkpoint: a killed run leaves no half checkpoint)
and metrics.jsonl, one line per step.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from dataengine.api import InputError

from .clouds import Normaliser, example_of, sample_points
from .model import PointE4D, PointEConfig
from .schedule import train_scheduler


@dataclass(frozen=True)
class PointETrainConfig:
    clip_frames: int = 9            # frames per loaded clip (the world model's tiny preset)
    height: int = 32
    width: int = 32
    batch_size: int = 8
    lr: float = 1e-3
    warmup: int = 20
    grad_clip: float = 1.0
    seed: int = 0
    model: PointEConfig = field(default_factory=PointEConfig)


def load_examples(data, split: str, cfg: PointETrainConfig, text_encoder, limit: int | None = None) -> list:
    """The split's clips as ClipExamples (point clouds + conditioning), in stored order."""
    from dataengine import open_dataset

    ds = open_dataset(str(data), split=split, modalities=["rgb", "depth"], num_frames=cfg.clip_frames,
                      resize=(cfg.height, cfg.width))
    out = []
    for item in ds:
        out.append(example_of(item, text_encoder, cfg.model.frames, cfg.model.image_size))
        if limit is not None and len(out) >= limit:
            break
    if not out:
        raise InputError(f"{data}: no clips in split {split!r} to train 4D Point-E on")
    return out


def _batch(examples, idx, cfg: PointETrainConfig, norm: Normaliser, rng):
    x0 = np.stack([norm.apply(sample_points(examples[i].clouds, cfg.model.points, rng)) for i in idx])
    return (torch.from_numpy(x0.astype(np.float32)), torch.stack([examples[i].image for i in idx]),
            torch.stack([examples[i].text for i in idx]))


def train_pointe(data, out: Path, cfg: PointETrainConfig = PointETrainConfig(), max_steps: int = 500,
                 max_seconds: float | None = None, progress: bool = True, examples: list | None = None) -> list[dict]:
    """Train on DATA's train split into the run folder OUT (a new folder); returns the metric rows."""
    from tqdm import tqdm

    from dataengine.api import save_checkpoint
    from world_model.common.text import MiniLMText

    out = Path(out)
    if (out / "checkpoints").exists():
        raise InputError(f"{out}: holds a 4D Point-E run already; choose another folder")
    examples = examples or load_examples(data, "train", cfg, MiniLMText(32))
    norm = Normaliser.fit(examples)
    torch.manual_seed(cfg.seed)
    model = PointE4D(cfg.model)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=1e-4)
    sched, gen, rng = train_scheduler(), torch.Generator().manual_seed(cfg.seed), np.random.default_rng(cfg.seed)
    out.mkdir(parents=True, exist_ok=True)
    rows, t0 = [], time.perf_counter()
    with open(out / "metrics.jsonl", "w") as log, tqdm(total=max_steps, unit="step", desc="4D Point-E",
                                                        disable=not progress) as bar:
        for step in range(1, max_steps + 1):
            x0, img, text = _batch(examples, rng.integers(0, len(examples), cfg.batch_size), cfg, norm, rng)
            noise = torch.randn(x0.shape, generator=gen)
            t = torch.randint(0, sched.config.num_train_timesteps, (len(x0),), generator=gen)
            loss = (model(sched.add_noise(x0, noise, t), t, model.condition(img, text)) - noise).square().mean()
            for g in opt.param_groups:
                g["lr"] = cfg.lr * min(1.0, step / max(1, cfg.warmup))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            rows.append({"step": step, "loss": float(loss.detach()), "seconds": round(time.perf_counter() - t0, 3)})
            log.write(json.dumps(rows[-1]) + "\n")
            bar.update(1)
            bar.set_postfix(loss=f"{rows[-1]['loss']:.4f}")
            if max_seconds is not None and time.perf_counter() - t0 >= max_seconds:
                break
    config = {"pointe": asdict(cfg), "normaliser": asdict(norm), "data": str(data),
              "parameters": model.num_parameters()}
    save_checkpoint(out, rows[-1]["step"], {"model": model.state_dict()}, config, {"step": rows[-1]["step"]})
    return rows
