"""The small trained VAE codec: trained from real shards by the CLI, saved whole, loaded with its
real diffusers loader, and a world model trained and sampled on its latents."""

from __future__ import annotations

import json

import pytest
import torch

from dataengine.errors import InputError
from world_model.diffusion.codec import make_codec
from world_model.diffusion.small_vae import SmallVAE, build_vae

pytest.importorskip("diffusers")


@pytest.fixture(scope="module")
def small_vae(built_dataset, tmp_path_factory):
    from world_model.cli import main

    out = tmp_path_factory.mktemp("codec") / "vae"
    assert main(["train-codec", str(built_dataset), "--out", str(out), "--max-steps", "3", "--factor", "4",
                 "--channels", "4", "--quiet"]) == 0
    return out


def test_train_codec_writes_a_whole_folder_with_its_report(small_vae, built_dataset, capsys):
    from world_model.cli import main

    report = json.loads((small_vae / "train_codec.json").read_text())
    assert report["steps"] == 3 and report["factor"] == 4 and report["channels"] == 4
    assert set(report["reconstruction_psnr_db"]) == {"rgb", "depth", "normal"}
    assert report["scaling_factor"] > 0
    assert not list(small_vae.parent.glob("*.partial-*"))
    assert main(["train-codec", str(built_dataset), "--out", str(small_vae), "--max-steps", "1"]) == 2
    assert "never overwritten" in capsys.readouterr().err
    assert main(["train-codec", str(built_dataset), "--out", str(small_vae) + "b", "--max-steps", "1",
                 "--size", "30x30"]) == 2
    assert "multiple of --factor 4" in capsys.readouterr().err


def test_the_codec_loads_from_its_folder_and_encodes_deterministically(small_vae):
    codec = make_codec({"name": "small_vae", "folder": str(small_vae), "factor": 4})
    assert isinstance(codec, SmallVAE) and codec.channels == 4 and codec.factor == 4
    video = torch.rand(1, 3, 3, 32, 32) * 2 - 1
    z = codec.encode(video)
    assert z.shape == (1, 3, 4, 8, 8) and torch.equal(z, codec.encode(video))
    assert codec.decode(z).shape == video.shape
    with pytest.raises(InputError, match="not multiples of 4"):
        codec.encode(torch.zeros(1, 1, 3, 30, 32))
    with pytest.raises(InputError, match="compresses 4x"):
        make_codec({"name": "small_vae", "folder": str(small_vae), "factor": 8})
    with pytest.raises(InputError, match="power of 2"):
        build_vae(factor=3)


def test_a_world_model_trains_and_predicts_on_small_vae_latents(small_vae, built_dataset, tmp_path, capsys):
    from world_model.cli import main
    from world_model.diffusion.runs import load_pipeline

    out = tmp_path / "run"
    args = ["train", str(built_dataset), "--out", str(out), "--max-steps", "1", "--quiet"]
    assert main(args + ["--codec-folder", str(small_vae), "--patch", "1"]) == 0
    pipe = load_pipeline(out)
    assert isinstance(pipe.codec, SmallVAE) and pipe.model.cfg.latent_channels == 4
    item = next(iter(__import__("dataengine").open_dataset(str(built_dataset), num_frames=9, resize=(32, 32))))
    pred = pipe.predict_clip(item, seed=0, steps=1)
    assert pred["rgb"].shape == (9, 32, 32, 3) and pred["depth"].shape == (9, 32, 32)
    assert pred["normal"].shape == (9, 32, 32, 3)
    assert main(args[:3] + [str(tmp_path / "bad")] + args[4:] + ["--codec-folder", str(small_vae),
                                                                  "--depth-curve", "9"]) == 2
    assert "--codec-folder replaces" in capsys.readouterr().err
