"""Inpainting as an option of the one sampler: the known blocks come out exactly as given, only they,
and they condition the rest."""

from __future__ import annotations

import pytest
import torch

from world_model.diffusion.model import RGBDNTransformer, get_preset
from world_model.diffusion.sample import Known, sample
from world_model.diffusion.schedule import Schedule

MODEL = dict(layers=1, heads=2, head_dim=16, sample_frames=5, sample_height=8, sample_width=8,
             max_text_tokens=8, time_embed_dim=16, latent_channels=4, text_dim=8)
C, F = 4, 3


@pytest.fixture(scope="module")
def parts():
    torch.manual_seed(0)
    model = RGBDNTransformer(get_preset("tiny", **MODEL)).eval()
    g = torch.Generator().manual_seed(1)
    clip = torch.randn(1, F, 3 * C, 8, 8, generator=g)
    return model, clip, torch.randn(1, 8, 8, generator=g)


@pytest.mark.parametrize("objective", ["residual", "release", "paper"])
def test_the_known_rgb_is_held_exactly_and_conditions_depth_and_normals(parts, objective):
    model, clip, text = parts
    run = lambda known=None: sample(model, Schedule(objective), clip[:, :1], F, text, seed=3, steps=3,  # noqa: E731
                                    known=known)
    held, free = run(Known(clip, ("rgb",))), run()
    assert torch.allclose(held[:, :, :C], clip[:, :, :C], atol=1e-5)
    assert torch.isfinite(held).all()
    assert not torch.allclose(held[:, 1:, C:], free[:, 1:, C:], atol=1e-4)   # the video steered the rest
    assert torch.equal(held, run(Known(clip, ("rgb",))))                      # a seed, one sample


def test_only_the_named_frames_and_modalities_are_held(parts):
    model, clip, text = parts
    out = sample(model, Schedule("residual"), clip[:, :1], F, text, seed=0, steps=3,
                 known=Known(clip, ("normal", "rgb"), frames=(2,)))
    assert torch.allclose(out[:, 2, :C], clip[:, 2, :C], atol=1e-5)
    assert torch.allclose(out[:, 2, 2 * C:], clip[:, 2, 2 * C:], atol=1e-5)
    assert not torch.allclose(out[:, 2, C:2 * C], clip[:, 2, C:2 * C], atol=1e-3)   # depth sampled
    assert not torch.allclose(out[:, 1, :C], clip[:, 1, :C], atol=1e-3)             # frame 1 sampled


def test_known_latents_of_another_shape_are_refused(parts):
    model, clip, text = parts
    with pytest.raises(ValueError, match=r"known latents \(1, 2, 12, 8, 8\): expected \[1, 3, 12, 8, 8\]"):
        sample(model, Schedule("residual"), clip[:, :1], F, text, steps=2, known=Known(clip[:, :2]))
    with pytest.raises(ValueError, match=r"known modalities \['colour'\]: expected some of rgb, depth, normal"):
        sample(model, Schedule("residual"), clip[:, :1], F, text, steps=2, known=Known(clip, ("colour",)))
