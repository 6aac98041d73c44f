"""Tiny randomly initialised model folders, saved exactly as `save_pretrained` saves real ones,
so the estimators load them through the same code path a user with real weights takes."""

from __future__ import annotations

import json
from pathlib import Path


def save_tiny_depth_anything(folder: Path) -> Path:
    import torch
    from transformers import (DepthAnythingConfig, DepthAnythingForDepthEstimation, Dinov2Config,
                              DPTImageProcessor)

    torch.manual_seed(0)
    backbone = Dinov2Config(hidden_size=16, num_hidden_layers=2, num_attention_heads=2,
                            intermediate_size=32, image_size=28, patch_size=14,
                            out_features=["stage1", "stage2"], reshape_hidden_states=False)
    config = DepthAnythingConfig(backbone_config=backbone, neck_hidden_sizes=[8, 16],
                                 reassemble_hidden_size=16, fusion_hidden_size=8, head_hidden_size=8,
                                 reassemble_factors=[2, 1], patch_size=14)
    DepthAnythingForDepthEstimation(config).eval().save_pretrained(folder)
    DPTImageProcessor(size={"height": 28, "width": 42}, keep_aspect_ratio=True, ensure_multiple_of=14,
                      do_pad=False).save_pretrained(folder)
    return folder


def save_tiny_marigold(folder: Path, kind: str) -> Path:
    import diffusers
    import torch
    from transformers import CLIPTextConfig, CLIPTextModel, CLIPTokenizer

    torch.manual_seed(0)
    unet = diffusers.UNet2DConditionModel(
        sample_size=8, in_channels=8, out_channels=4, block_out_channels=(8, 16), layers_per_block=1,
        down_block_types=("DownBlock2D", "CrossAttnDownBlock2D"),
        up_block_types=("CrossAttnUpBlock2D", "UpBlock2D"), cross_attention_dim=16,
        attention_head_dim=2, norm_num_groups=4)
    vae = diffusers.AutoencoderKL(
        in_channels=3, out_channels=3, block_out_channels=(8, 8), layers_per_block=1,
        down_block_types=("DownEncoderBlock2D",) * 2, up_block_types=("UpDecoderBlock2D",) * 2,
        latent_channels=4, norm_num_groups=4)
    scheduler = diffusers.DDIMScheduler(prediction_type="v_prediction", timestep_spacing="trailing",
                                        beta_schedule="scaled_linear", clip_sample=False,
                                        set_alpha_to_one=False)
    vocab_dir = folder.parent / f".{folder.name}_vocab"
    vocab_dir.mkdir(parents=True, exist_ok=True)
    (vocab_dir / "vocab.json").write_text(json.dumps({"<|startoftext|>": 0, "<|endoftext|>": 1,
                                                      "a</w>": 2, "a": 3}))
    (vocab_dir / "merges.txt").write_text("#version: 0.2\n")
    tokenizer = CLIPTokenizer(str(vocab_dir / "vocab.json"), str(vocab_dir / "merges.txt"),
                              model_max_length=8)
    text_encoder = CLIPTextModel(CLIPTextConfig(
        hidden_size=16, intermediate_size=32, num_attention_heads=2, num_hidden_layers=1,
        vocab_size=4, max_position_embeddings=8, bos_token_id=0, eos_token_id=1, pad_token_id=1))
    cls = diffusers.MarigoldDepthPipeline if kind == "depth" else diffusers.MarigoldNormalsPipeline
    pipe = cls(unet=unet, vae=vae, scheduler=scheduler, text_encoder=text_encoder,
               tokenizer=tokenizer, prediction_type=kind if kind == "depth" else "normals",
               default_denoising_steps=1, default_processing_resolution=32)
    pipe.save_pretrained(folder)
    return folder
