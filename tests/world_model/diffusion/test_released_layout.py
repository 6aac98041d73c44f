"""The released TesserAct checkpoint layout as the release's own code writes and reads it.

Where the release's repository is mirrored here, its model modules (`tesseract/modules/
embeddings.py`, `tesseract_model.py`) are loaded from the mirror into a temporary folder at test
time (never copied into this repository) and run beside ours on a tiny configuration: their
training script's save is the fixture, their inference script's load is the reference. The
CogVideoX-I2V base and the paper preset's sizes need stock diffusers only.
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pytest
import release_source
import torch

from dataengine.errors import InputError
from world_model.diffusion.model import RGBDNTransformer, get_preset
from world_model.diffusion.released import load_released, save_released

C = 4          # latent channels per modality (16 in CogVideoX-5b-I2V)
BASE = dict(num_attention_heads=2, attention_head_dim=16, in_channels=2 * C, out_channels=C, time_embed_dim=16,
            text_embed_dim=16, num_layers=2, sample_width=8, sample_height=8, sample_frames=9, patch_size=2,
            max_text_seq_length=8, use_rotary_positional_embeddings=True, use_learned_positional_embeddings=True)


@pytest.fixture(scope="module")
def release(tmp_path_factory):
    """The release's model module, loaded from the mirror (release_source.py)."""
    if not release_source.available():
        pytest.skip("the released TesserAct repository is not mirrored here")
    tmp = tmp_path_factory.mktemp("release")
    try:
        yield release_source.load_release(tmp)["tesseract_model"]
    finally:
        release_source.unload_release(tmp)


@pytest.fixture(scope="module")
def base_folder(tmp_path_factory):
    """A CogVideoX-I2V transformer folder (stock diffusers' save_pretrained, sharded): in_channels
    2C, learned positions beside RoPE, `patch_embed.pos_embedding` in the weights."""
    from diffusers import CogVideoXTransformer3DModel

    torch.manual_seed(0)
    folder = tmp_path_factory.mktemp("cogvideox") / "transformer"
    CogVideoXTransformer3DModel(**BASE).save_pretrained(folder, max_shard_size="100KB")
    return folder


@pytest.fixture(scope="module")
def trained_folder(release, base_folder, tmp_path_factory):
    """A TesserAct checkpoint written as the release's training script writes it
    (tesseract/i2v_depth_normal_sft.py): lines 401-407 load the base with `from_pretrained_modify`
    (bf16); 409-412 (`--ignore_learned_positional_embeddings`, passed by
    train_i2v_depth_normal_sft.sh) delete `patch_embed.pos_embedding` and set the flags on the
    in-memory config only; 429-430 add the depth/normal input channels the same way; training
    changes the zero-initialised projectors and the head (here: random values); 1000-1011 cast to
    bf16 and `save_pretrained(..., safe_serialization=True, max_shard_size="5GB")` (a smaller
    shard size here, so that the tiny model is sharded too)."""
    torch.manual_seed(1)
    model = release.TesserActDepthNormal.from_pretrained_modify(str(base_folder), torch_dtype=torch.bfloat16)
    del model.patch_embed.pos_embedding
    model.patch_embed.use_learned_positional_embeddings = False
    model.config.use_learned_positional_embeddings = False
    model.config.in_channels += 4 * C
    with torch.no_grad():
        for name in ("depth_proj", "normal_proj"):
            getattr(model.patch_embed, name).weight.normal_(0, 0.05)
    folder = tmp_path_factory.mktemp("tesseract") / "transformer"
    model.to(torch.bfloat16).save_pretrained(folder, safe_serialization=True, max_shard_size="100KB")
    return folder


def release_inference_model(release, folder: Path):
    """The release's model as inference/inference_rgbdn_sft.py loads it (lines 66-75), in fp32."""
    model = release.TesserActDepthNormal.from_pretrained_modify(str(folder), torch_dtype=torch.float32).eval()
    model.config.in_channels += 4 * C
    del model.patch_embed.pos_embedding
    model.patch_embed.use_learned_positional_embeddings = False
    model.config.use_learned_positional_embeddings = False
    return model


def pipeline_rotary(model, frames: int, h: int, w: int):
    """RoPE for frames x h x w latents as diffusers' CogVideoX I2V pipeline (the release
    pipeline's base class) computes it, from the pixel size."""
    from diffusers import CogVideoXImageToVideoPipeline

    pipe = SimpleNamespace(vae_scale_factor_spatial=8, transformer=model)
    return CogVideoXImageToVideoPipeline._prepare_rotary_positional_embeddings(
        pipe, h * 8, w * 8, frames, torch.device("cpu"))


def inputs(frames: int, h: int, w: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(1, frames, 6 * C, h, w, generator=g), torch.randn(1, 8, 16, generator=g),
            torch.tensor([500]))


def test_saved_config_is_the_base_one(trained_folder):
    cfg = json.loads((trained_folder / "config.json").read_text())
    assert cfg["use_learned_positional_embeddings"] is True and cfg["in_channels"] == 2 * C
    index = json.loads((trained_folder / "diffusion_pytorch_model.safetensors.index.json").read_text())
    assert len(set(index["weight_map"].values())) > 1 and "patch_embed.pos_embedding" not in index["weight_map"]


@pytest.mark.parametrize("size", [(3, 8, 8), (2, 12, 6)])      # the base grid, and another bucket
def test_release_training_output_loads_and_matches_release_inference(release, trained_folder, size):
    ours = load_released(trained_folder).eval()
    assert not ours.cfg.learned_positions
    theirs = release_inference_model(release, trained_folder)
    x, text, t = inputs(*size)
    with torch.no_grad():
        want = theirs(x, text, t, image_rotary_emb=pipeline_rotary(theirs, *size), return_dict=False)[0]
        got = ours(x, text, t)
    assert got.shape == want.shape == (1, size[0], 3 * C, *size[1:])
    assert (got - want).abs().max() < 1e-5
    assert got[:, :, C:].abs().max() > 1e-3          # depth and normal come out (the head is used)


def test_saved_layout_opens_in_release_inference(release, trained_folder, tmp_path):
    """What save_released writes, the release's inference reads (it deletes pos_embedding: a
    config without the learned flag would be an AttributeError there)."""
    ours = load_released(trained_folder).eval()
    folder = save_released(ours, tmp_path / "saved", dtype=torch.bfloat16, max_shard_bytes=50_000)
    theirs = release_inference_model(release, folder)
    again = load_released(folder).eval()
    x, text, t = inputs(2, 8, 8, seed=1)
    with torch.no_grad():
        want = theirs(x, text, t, image_rotary_emb=pipeline_rotary(theirs, 2, 8, 8), return_dict=False)[0]
        got = again(x, text, t)
    assert (got - want).abs().max() < 1e-5


def test_cogvideox_i2v_folder_loads_rope_only_as_the_release_trains_it(base_folder):
    """The base's learned positions are dropped (release: --ignore_learned_positional_embeddings);
    with zero depth/normal projectors the RGB output is stock diffusers' RoPE-only model's."""
    from diffusers import CogVideoXTransformer3DModel

    from world_model.diffusion.released import read_weights

    ours = load_released(base_folder).eval()
    stock = CogVideoXTransformer3DModel(**{**BASE, "use_learned_positional_embeddings": False}).eval()
    state = read_weights(base_folder)
    del state["patch_embed.pos_embedding"]
    stock.load_state_dict(state)
    x, text, t = inputs(2, 6, 10)                      # not the base's 8 x 8 grid
    with torch.no_grad():
        want = stock(x[:, :, :2 * C], text, t, image_rotary_emb=pipeline_rotary(stock, 2, 6, 10),
                     return_dict=False)[0]
        got = ours(x, text, t)
    assert (got[:, :, :C] - want).abs().max() < 1e-5


def test_learned_positions_keyword(base_folder, tmp_path):
    assert load_released(base_folder, learned_positions=False).cfg.learned_positions is False
    kept = load_released(base_folder, learned_positions=True)
    assert kept.transformer.patch_embed.use_learned_positional_embeddings
    save_released(load_released(base_folder), tmp_path / "rope")
    with pytest.raises(InputError, match="no patch_embed.pos_embedding"):
        load_released(tmp_path / "rope", learned_positions=True)


def test_bf16_load_keeps_dtype_on_request(base_folder):
    assert next(load_released(base_folder, dtype=torch.bfloat16).parameters()).dtype == torch.bfloat16


@pytest.mark.parametrize("latents", [(13, 60, 80), (3, 32, 40)])   # 49 x 480 x 640 and 9 x 256 x 320
def test_paper_preset_runs_at_its_training_sizes_on_the_meta_device(latents):
    with torch.device("meta"):
        model = RGBDNTransformer(get_preset("paper"))
        F, h, w = latents
        out = model(torch.empty(1, F, 96, h, w), torch.empty(1, 226, 4096), torch.zeros(1, dtype=torch.long))
    assert out.shape == (1, F, 48, h, w)


def test_learned_positions_fail_off_the_base_grid_which_is_why_the_paper_preset_drops_them():
    with torch.device("meta"):
        model = RGBDNTransformer(get_preset("paper", learned_positions=True))
        with pytest.raises(ValueError, match="different resolution"):
            model(torch.empty(1, 13, 96, 60, 80), torch.empty(1, 226, 4096), torch.zeros(1, dtype=torch.long))


def test_broken_folders_are_named(base_folder, tmp_path):
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(base_folder, broken)
    shard = sorted(broken.glob("*-of-*.safetensors"))[0]
    shard.unlink()
    with pytest.raises(InputError, match="names missing files"):
        load_released(broken)
    shard.write_bytes(b"not safetensors")
    with pytest.raises(InputError, match="not a readable safetensors file"):
        load_released(broken)
    (broken / "config.json").write_text("{")
    with pytest.raises(InputError, match="config.json: not a readable JSON config"):
        load_released(broken)
