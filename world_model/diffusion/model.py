"""The RGB-DN video diffusion transformer (paper Sec. 4.1) on diffusers' CogVideoX blocks (its size:
model_config.py; the named sizes: presets.py; the noise schedule: schedule.py).

Input per latent frame: [v_t, v_0, d_t, d_0, n_t, n_0], C channels each (the noisy and the first
frame's latents of RGB, depth and normals). The backbone is diffusers' stock
`CogVideoXTransformer3DModel` with in_channels = 6C: its one patch projection is the paper's sum of
an RGB projector and zero-initialised depth and normal projectors (the new input columns start at
zero, so an untrained model sees RGB only, as the pretrained one did). RGB comes out of the stock
output projection. The depth/normal head (`dn_out_proj`, `dn_out`) reads the predicted RGB, the
depth and normal latents and the backbone's hidden states after `norm_out`, taken with a forward
hook, never a copy of the backbone's `forward`. Parameter names follow the released TesserAct
checkpoint (`released.py` maps them).
"""

from __future__ import annotations

from dataclasses import asdict

import torch
from torch import nn

from . import presets
from .model_config import ModelConfig

__all__ = ["ModelConfig", "RGBDNTransformer", "get_preset", "rotary_embedding"]


def get_preset(name: str, **overrides) -> ModelConfig:
    """The named preset's model size with `overrides` (presets.py holds the presets)."""
    return presets.model_config(name, **overrides)


class Conv3DNet(nn.Module):
    """Conv3d stack with ReLU; `model` indices match the released checkpoint (0, 2, 4)."""

    def __init__(self, cin: int, hidden: int, cout: int):
        super().__init__()
        self.model = nn.Sequential(nn.Conv3d(cin, hidden, 5, padding=2), nn.ReLU(),
                                   nn.Conv3d(hidden, hidden, 5, padding=2), nn.ReLU(),
                                   nn.Conv3d(hidden, cout, 3, padding=1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.model(x)


class MLP(nn.Module):
    def __init__(self, cin: int, hidden: int, cout: int):
        super().__init__()
        self.model = nn.Sequential(nn.Linear(cin, hidden), nn.ReLU(), nn.Linear(hidden, cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.model(x)


class RGBDNTransformer(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        from diffusers import CogVideoXTransformer3DModel

        self.cfg = cfg
        C, p, D = cfg.latent_channels, cfg.patch, cfg.width
        self.transformer = CogVideoXTransformer3DModel(
            num_attention_heads=cfg.heads, attention_head_dim=cfg.head_dim, in_channels=6 * C,
            out_channels=C, time_embed_dim=cfg.time_embed_dim, text_embed_dim=cfg.text_dim,
            num_layers=cfg.layers, sample_width=cfg.sample_width, sample_height=cfg.sample_height,
            sample_frames=(cfg.sample_frames - 1) * 4 + 1, patch_size=p,
            max_text_seq_length=cfg.max_text_tokens, use_rotary_positional_embeddings=True,
            use_learned_positional_embeddings=cfg.learned_positions)
        with torch.no_grad():   # depth and normal projectors start at zero (paper Sec. 4.1)
            self.transformer.patch_embed.proj.weight[:, 2 * C:] = 0
        hidden = cfg.dn_hidden or D // 4
        self.dn_out_proj = Conv3DNet(5 * C, hidden, hidden)
        self.dn_out = MLP(D + hidden * p * p, 2 * D, 2 * C * p * p)
        self._final_hidden: torch.Tensor | None = None
        self.transformer.norm_out.register_forward_hook(self._keep_final_hidden)

    def _keep_final_hidden(self, module, args, output) -> None:
        self._final_hidden = output

    def forward(self, latents: torch.Tensor, text: torch.Tensor, timestep: torch.Tensor) -> torch.Tensor:
        """latents [B,F,6C,h,w], text [B,L,text_dim], timestep [B] -> [B,F,3C,h,w] (RGB, depth,
        normal predictions; what they predict, noise, velocity or clean latents, is the schedule's)."""
        B, F, C6, h, w = latents.shape
        C, p = self.cfg.latent_channels, self.cfg.patch
        if C6 != 6 * C or h % p or w % p:
            raise ValueError(f"latents {tuple(latents.shape)}: expected [B, F, {6 * C}, h, w] with h, w "
                             f"multiples of {p}")
        if self.cfg.first_frame_everywhere:
            latents = first_frame_everywhere(latents, C)
        rotary = rotary_embedding(self.cfg, F, h // p, w // p, latents.device)
        rgb = self.transformer(latents, text, timestep, image_rotary_emb=rotary, return_dict=False)[0]
        hidden, self._final_hidden = self._final_hidden, None
        dn_in = torch.cat([rgb, latents[:, :, 2 * C:]], dim=2).transpose(1, 2)   # [B,5C,F,h,w]
        feat = self.dn_out_proj(dn_in).transpose(1, 2)                          # [B,F,c,h,w]
        feat = feat.reshape(B, F, -1, h // p, p, w // p, p).permute(0, 1, 3, 5, 2, 4, 6)
        feat = feat.flatten(4, 6).flatten(1, 3)                                 # [B,F*h/p*w/p, c*p*p]
        dn = self.dn_out(torch.cat([hidden, feat], dim=-1))
        dn = dn.reshape(B, F, h // p, w // p, -1, p, p).permute(0, 1, 4, 2, 5, 3, 6)
        dn = dn.flatten(5, 6).flatten(3, 4)                                     # [B,F,2C,h,w]
        return torch.cat([rgb, dn], dim=2)

    def zero_output(self) -> None:
        """Zero the last layers of both heads: an untrained model predicts 0 (with the "residual"
        objective: no change from the first frame, schedule.py)."""
        with torch.no_grad():
            for layer in (self.transformer.proj_out, self.dn_out.model[-1]):
                layer.weight.zero_()
                layer.bias.zero_()

    def config_dict(self) -> dict:
        return asdict(self.cfg)


def first_frame_everywhere(latents: torch.Tensor, C: int) -> torch.Tensor:
    """[B, F, 6C, h, w] model input ([v_t, v_0, d_t, d_0, n_t, n_0], batches.model_input) with frame
    0's conditioning channels copied to every frame. CogVideoX-I2V conditions frame 0 only (zeros
    after it), so a frame's token must find its first-frame content by attention; a small model
    learns the change from the first frame faster when each token sees it in place (measured:
    docs/design/cpu_presets.md). Classifier-free guidance's unconditional pass (zero conditioning)
    stays zero."""
    x = latents.unflatten(2, (3, 2, C))                  # [B, F, modality, (noisy, condition), C, h, w]
    cond = x[:, :1, :, 1:].expand(-1, x.shape[1], -1, -1, -1, -1, -1)
    return torch.cat([x[:, :, :, :1], cond], dim=3).flatten(2, 4)


def rotary_embedding(cfg: ModelConfig, frames: int, grid_h: int, grid_w: int, device):
    """3D RoPE (cos, sin) for a frames x grid_h x grid_w token grid, cropped from the preset's base
    grid as diffusers' CogVideoX pipeline does (so released weights see the positions they saw)."""
    from diffusers.models.embeddings import get_3d_rotary_pos_embed
    from diffusers.pipelines.cogvideo.pipeline_cogvideox import get_resize_crop_region_for_grid

    base_h, base_w = cfg.sample_height // cfg.patch, cfg.sample_width // cfg.patch
    crops = get_resize_crop_region_for_grid((grid_h, grid_w), base_w, base_h)
    cos, sin = get_3d_rotary_pos_embed(embed_dim=cfg.head_dim, crops_coords=crops,
                                       grid_size=(grid_h, grid_w), temporal_size=frames, device=device)
    return cos, sin
