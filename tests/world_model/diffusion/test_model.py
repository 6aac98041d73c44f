"""The RGB-DN transformer: shapes, the zero-initialised depth/normal inputs, the hook-read DN head,
and the released checkpoint layout (a tiny model saved in it and loaded back)."""

from __future__ import annotations

import json

import pytest
import torch

from dataengine.errors import InputError
from world_model.diffusion.model import RGBDNTransformer, get_preset
from world_model.diffusion.released import from_released, load_released, save_released, to_released

TINY = get_preset("tiny", layers=1, heads=2, head_dim=16, latent_channels=4, text_dim=8,
                  max_text_tokens=4, time_embed_dim=16, sample_frames=3, sample_height=8, sample_width=8,
                  first_frame_everywhere=False)     # the release's layout: conditioning on frame 0 only


def _inputs(seed=0, B=2, F=3, h=8, w=8):
    g = torch.Generator().manual_seed(seed)
    C = TINY.latent_channels
    return (torch.randn(B, F, 6 * C, h, w, generator=g), torch.randn(B, 4, TINY.text_dim, generator=g),
            torch.tensor([3, 700])[:B])


def test_output_layout_and_backward():
    torch.manual_seed(0)
    model = RGBDNTransformer(TINY)
    x, text, t = _inputs()
    out = model(x, text, t)
    assert out.shape == (2, 3, 3 * TINY.latent_channels, 8, 8)
    out.square().mean().backward()
    assert model.dn_out.model[0].weight.grad is not None
    assert model.transformer.patch_embed.proj.weight.grad is not None


def test_an_untrained_backbone_ignores_depth_and_normal_inputs():
    """The new projector columns start at zero: changing d/n latents leaves the RGB output alone."""
    torch.manual_seed(0)
    model = RGBDNTransformer(TINY).eval()
    x, text, t = _inputs()
    C = TINY.latent_channels
    y = x.clone()
    y[:, :, 2 * C:] = torch.randn_like(y[:, :, 2 * C:])
    with torch.no_grad():
        a, b = model(x, text, t), model(y, text, t)
    assert torch.allclose(a[:, :, :C], b[:, :, :C], atol=1e-6)
    assert not torch.allclose(a[:, :, C:], b[:, :, C:])       # the DN head does read them


def test_wrong_latent_channels_are_named():
    model = RGBDNTransformer(TINY)
    with pytest.raises(ValueError, match="expected \\[B, F, 24, h, w\\]"):
        model(torch.zeros(1, 3, 20, 8, 8), torch.zeros(1, 4, 8), torch.tensor([1]))


def test_released_layout_round_trip(tmp_path):
    torch.manual_seed(1)
    model = RGBDNTransformer(TINY).eval()
    with torch.no_grad():   # non-zero depth/normal projectors, so the concatenation is exercised
        model.transformer.patch_embed.proj.weight.normal_()
    folder = save_released(model, tmp_path / "tesseract")
    cfg = json.loads((folder / "config.json").read_text())
    assert cfg["in_channels"] == 2 * TINY.latent_channels       # the released (v_t, v_0) layout
    from safetensors.torch import load_file

    keys = set(load_file(str(folder / "diffusion_pytorch_model.safetensors")))
    assert {"patch_embed.depth_proj.weight", "patch_embed.normal_proj.weight",
            "dn_out_proj.model.0.weight", "dn_out.model.2.bias", "proj_out.weight"} <= keys
    assert not any(k.startswith("transformer.") for k in keys)
    loaded = load_released(folder).eval()
    x, text, t = _inputs(seed=2)
    with torch.no_grad():
        assert torch.allclose(model(x, text, t), loaded(x, text, t), atol=1e-6)


def test_a_cogvideox_i2v_folder_loads_with_zero_dn_projectors(tmp_path):
    """CogVideoX-5b-I2V's transformer has no depth/normal projectors nor DN head."""
    torch.manual_seed(2)
    model = RGBDNTransformer(TINY)
    folder = save_released(model, tmp_path / "cogvideox")
    from safetensors.torch import load_file, save_file

    path = folder / "diffusion_pytorch_model.safetensors"
    state = {k: v for k, v in load_file(str(path)).items()
             if not k.startswith(("dn_out", "patch_embed.depth_proj", "patch_embed.normal_proj"))}
    save_file(state, str(path))
    loaded = load_released(folder)
    C = TINY.latent_channels
    assert torch.count_nonzero(loaded.transformer.patch_embed.proj.weight[:, 2 * C:]) == 0


def test_key_mapping_is_its_own_inverse():
    model = RGBDNTransformer(TINY)
    state = model.state_dict()
    back = from_released(to_released(state, TINY.latent_channels), TINY.latent_channels)
    assert back.keys() == state.keys() and all(torch.equal(back[k], state[k]) for k in state)


def test_missing_folder_and_files_are_named(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_released(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "config.json").write_text("{}")
    with pytest.raises(InputError, match="no weights"):
        load_released(tmp_path / "empty")


def test_first_frame_everywhere_copies_frame_zeros_conditioning_only():
    """Hand-checked layout: channels [v_t, v_0, d_t, d_0, n_t, n_0] of C each; frames 1.. get frame
    0's v_0, d_0, n_0 and keep their own noisy v_t, d_t, n_t."""
    from world_model.diffusion.model import first_frame_everywhere

    C, F = 2, 3
    x = torch.arange(F * 6 * C, dtype=torch.float32).reshape(1, F, 6 * C, 1, 1)
    y = first_frame_everywhere(x, C)
    noisy = [0, 1, 4, 5, 8, 9]
    cond = [2, 3, 6, 7, 10, 11]
    assert torch.equal(y[:, :, noisy], x[:, :, noisy])
    assert torch.equal(y[:, :, cond], x[:, :1, cond].expand(-1, F, -1, -1, -1))
    assert y.shape == x.shape


def test_first_frame_everywhere_changes_what_later_frames_see():
    import dataclasses

    torch.manual_seed(0)
    model = RGBDNTransformer(dataclasses.replace(TINY, first_frame_everywhere=True)).eval()
    x, text, t = _inputs()
    C = TINY.latent_channels
    x[:, 1:, C:2 * C] = 0                               # the I2V layout: conditioning on frame 0 only
    moved = x.clone()
    moved[:, 0, C:2 * C] += 1.0                        # another first frame ...
    with torch.no_grad():
        a, b = model(x, text, t), model(moved, text, t)
        later = x.clone()
        later[:, 1:, C:2 * C] = 5.0                    # ... while later frames' own conditioning is ignored
        assert torch.equal(model(later, text, t), a)
    assert not torch.allclose(a[:, 1:], b[:, 1:])


def test_the_release_format_refuses_a_model_conditioned_on_every_frame(tmp_path):
    import dataclasses

    model = RGBDNTransformer(dataclasses.replace(TINY, first_frame_everywhere=True))
    with pytest.raises(InputError, match="first_frame_everywhere"):
        save_released(model, tmp_path / "out")
    assert not (tmp_path / "out").exists()
