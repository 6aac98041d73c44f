"""The shipped presets: one `Preset` per name, holding the model's size (ModelConfig), the
training run (TrainConfig) and the codec its latents come from. `world-model train --preset`,
model.get_preset and train.TRAIN_PRESETS all read this one table.

- tiny:  2 CPU cores, minutes: pixel-unshuffle latents of 32x32 RGB-DN clips (C = 12), MiniLM text,
         the first frame as every frame's conditioning (model.first_frame_everywhere: measured on
         unseen scenes, docs/design/cpu_presets.md);
- small: a CPU-hours / small-GPU model on 64x64 clips;
- paper: CogVideoX-5b-I2V (42 layers, 48 x 64 heads, T5-XXL text, VAE latents of 16 channels,
  49 frames 480x640 -> 13 x 60 x 80 latents), trained as released. RoPE only, as released: the
  release drops the base's learned positions (fixed to its 60 x 90 grid), so it trains and samples
  at 480x640 and other sizes; 60 x 90 stays the grid RoPE positions are cropped from.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from dataengine.api import InputError

from .model_config import ModelConfig
from .train_config import TrainConfig


@dataclass(frozen=True)
class Preset:
    model: ModelConfig
    train: TrainConfig
    codec: dict                     # codec.make_codec's description; a VAE's folder comes from --vae

    def training_codec(self, vae: str | None = None, overrides: dict | None = None):
        """The codec a run of this preset trains with: the VAE in `vae` when given, else the
        preset's own (a VAE preset then asks for --vae) with a run's `overrides` (TrainConfig.codec:
        a pixel-unshuffle codec's factor and depth_curve)."""
        from .codec import make_codec

        desc = {"name": "cogvideox_vae", "folder": vae} if vae else self.codec
        if overrides and overrides.get("name") == "small_vae":
            if set(overrides) != {"name", "folder"} or self.codec["name"] != "pixel_unshuffle":
                raise InputError(f"codec {sorted(overrides)}: a small VAE takes its folder alone, in place "
                                 f"of a pixel-unshuffle codec (this preset's: {self.codec['name']})")
            return make_codec(overrides)
        if overrides:
            unknown = set(overrides) - {"factor", "depth_curve"}
            if desc["name"] != "pixel_unshuffle" or unknown:
                raise InputError(f"codec overrides {sorted(overrides)}: only a pixel-unshuffle codec's factor "
                                 f"and depth_curve can be changed (this run's codec: {desc['name']})")
            desc = {**desc, **overrides}
        if desc["name"] == "cogvideox_vae" and not desc.get("folder"):
            raise InputError(f"the {self.train.preset} preset trains on CogVideoX VAE latents: give --vae DIR "
                             "(a local AutoencoderKLCogVideoX folder, e.g. CogVideoX-5b-I2V/vae)")
        return make_codec(desc)


def _preset(name: str, model: ModelConfig, codec: dict, **train) -> Preset:
    return Preset(model, TrainConfig(preset=name, **train), codec)


PIXELS = {"name": "pixel_unshuffle", "factor": 2}
PRESETS: dict[str, Preset] = {p.train.preset: p for p in (
    _preset("tiny", ModelConfig(layers=2, heads=2, head_dim=32, latent_channels=12, text_dim=384,
                                max_text_tokens=32, time_embed_dim=64, sample_frames=9, sample_height=16,
                                sample_width=16, first_frame_everywhere=True), PIXELS,
            lr=1e-3),                # measured against 3e-4 on unseen scenes (docs/design/cpu_presets.md)
    _preset("small", ModelConfig(layers=8, heads=4, head_dim=64, latent_channels=12, text_dim=384,
                                 max_text_tokens=32, time_embed_dim=256, sample_frames=13, sample_height=32,
                                 sample_width=32), PIXELS,
            frames=13, height=64, width=64, lr=2e-4),
    # trained as released (train_i2v_depth_normal_sft.sh): no EMA (ema 0: the "ema" weights are the
    # model's), no text dropout (its guidance's "without text" is the empty prompt's embedding)
    _preset("paper", ModelConfig(layers=42, heads=48, head_dim=64, latent_channels=16, text_dim=4096,
                                 max_text_tokens=226, time_embed_dim=512, sample_frames=13, sample_height=60,
                                 sample_width=90), {"name": "cogvideox_vae"},
            frames=49, height=480, width=640, batch_size=1, lr=5e-5, warmup=200, ema=0.0, text_dropout=0.0,
            objective="release", precision="bf16", grad_checkpointing=True, parallel="fsdp",
            checkpoint_every=1000),
)}


def get(name: str) -> Preset:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return PRESETS[name]


def model_config(name: str, **overrides) -> ModelConfig:
    """The preset's model size with `overrides` (a run's `train.model`, tests' smaller models)."""
    return replace(get(name).model, **overrides)
