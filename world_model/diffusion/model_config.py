"""The transformer's size and shape (model.py builds it; presets.py names the shipped sizes)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ModelConfig:
    layers: int
    heads: int
    head_dim: int
    latent_channels: int            # C: channels per modality and latent frame
    text_dim: int                   # width of the text encoder's token embeddings
    max_text_tokens: int
    time_embed_dim: int
    sample_frames: int              # latent frames, height, width the RoPE grid is based on
    sample_height: int
    sample_width: int
    patch: int = 2
    dn_hidden: int | None = None    # DN head width (default: width / 4, as released)
    learned_positions: bool = False  # CogVideoX-5b-I2V's learned positions beside RoPE (the release drops them)
    first_frame_everywhere: bool = False   # every frame's conditioning channels get the first frame (model.py)

    @property
    def width(self) -> int:
        return self.heads * self.head_dim
