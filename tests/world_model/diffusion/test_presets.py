"""One preset table (presets.py): the model size, the training run and the codec of each name; the
older entry points read it."""

from __future__ import annotations

import pytest

from dataengine.errors import InputError
from world_model.diffusion import presets
from world_model.diffusion.codec import PixelUnshuffle
from world_model.diffusion.model import get_preset
from world_model.diffusion.train import TRAIN_PRESETS


def test_every_entry_point_reads_the_one_table():
    assert list(presets.PRESETS) == ["tiny", "small", "paper"] == list(TRAIN_PRESETS)
    for name, p in presets.PRESETS.items():
        assert p.train.preset == name and TRAIN_PRESETS[name] is p.train and get_preset(name) == p.model
    assert get_preset("tiny", layers=1).layers == 1 and presets.PRESETS["tiny"].model.layers == 2


def test_each_preset_says_its_codec():
    tiny = presets.get("tiny").training_codec()
    assert isinstance(tiny, PixelUnshuffle) and tiny.channels == presets.get("tiny").model.latent_channels
    with pytest.raises(InputError, match="the paper preset trains on CogVideoX VAE latents: give --vae DIR"):
        presets.get("paper").training_codec()
    with pytest.raises(ValueError, match="unknown preset 'huge'; known: tiny, small, paper"):
        presets.get("huge")
