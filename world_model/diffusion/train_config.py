"""A training run's configuration (train.py runs it; presets.py names the shipped ones). Its fields
are the `train` section of a run folder's config.json (run_config.TrainSection checks them)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class TrainConfig:
    preset: str = "tiny"
    frames: int = 9                 # frames per clip (evenly spaced over the episode)
    height: int = 32
    width: int = 32
    batch_size: int = 4
    lr: float = 3e-4
    betas: tuple[float, float] = (0.9, 0.95)
    weight_decay: float = 1e-3
    warmup: int = 20
    grad_clip: float = 1.0
    ema: float = 0.99
    text_dropout: float = 0.1
    objective: str = "residual"
    modalities: tuple[str, ...] = ("rgb", "depth", "normal")   # ("rgb",): the RGB-only twin (Table 2)
    keyframes: bool = False         # clips = the first frame + the keyframes fitted to `frames` (keyframes.py)
    precision: str = "fp32"         # "bf16": the forward under bf16 autocast (weights and optimizer fp32)
    grad_checkpointing: bool = False   # recompute the transformer blocks' activations in backward
    parallel: str = "ddp"           # under torchrun: "ddp" or "fsdp" (not part of the run's identity)
    workers: int = 0                # DataLoader worker processes (not part of the run's identity)
    checkpoint_every: int = 100
    seed: int = 0
    vae: str | None = None          # a local AutoencoderKLCogVideoX folder (full-size presets)
    t5: str | None = None           # a local T5 encoder folder (the paper preset's text)
    model: dict = field(default_factory=dict)   # ModelConfig overrides (tests: smaller still)
    codec: dict = field(default_factory=dict)   # pixel-unshuffle codec overrides: factor, depth_curve

