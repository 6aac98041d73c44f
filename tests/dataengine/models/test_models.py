"""Shared model utilities: device choice, checkpoint folders, seeding (real safetensors files)."""

from __future__ import annotations

import random

import numpy as np
import pytest
import torch

from dataengine.errors import InputError
from dataengine.models.checkpoint import latest_checkpoint, load_checkpoint, save_checkpoint
from dataengine.models.device import resolve_device
from dataengine.models.seeding import seed_everything


def test_device_choice():
    assert resolve_device("cpu", "test").type == "cpu"
    assert resolve_device("auto", "test").type == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(InputError, match="test: bad device 'nosuch'"):
        resolve_device("nosuch", "test")
    if not torch.cuda.is_available():
        with pytest.raises(InputError, match="no CUDA device"):
            resolve_device("cuda", "test")


def test_checkpoint_round_trip_and_latest(tmp_path):
    model = torch.nn.Linear(3, 2)
    assert latest_checkpoint(tmp_path) is None
    save_checkpoint(tmp_path, 1, {"model": model.state_dict()}, {"preset": "tiny"}, {"step": 1})
    with torch.no_grad():
        model.weight += 1
    folder = save_checkpoint(tmp_path, 2, {"model": model.state_dict()}, {"preset": "tiny"}, {"step": 2})
    assert latest_checkpoint(tmp_path) == folder and folder.name == "step-000002"
    tensors, config, state = load_checkpoint(folder, ("model",))
    assert torch.equal(tensors["model"]["weight"], model.weight) and state == {"step": 2}
    assert config == {"preset": "tiny"}
    with pytest.raises(InputError, match="no ema.safetensors"):
        load_checkpoint(folder, ("model", "ema"))


def test_a_killed_save_leaves_the_last_checkpoint_as_it_was(tmp_path):
    model = torch.nn.Linear(3, 2)
    done = save_checkpoint(tmp_path, 1, {"model": model.state_dict()}, {}, {})
    stale = tmp_path / "checkpoints" / ".step-000002.999999.tmp"   # what a kill mid-save leaves
    stale.mkdir()
    (stale / "model.safetensors").write_bytes(b"half")
    assert latest_checkpoint(tmp_path) == done
    (tmp_path / "checkpoints" / "latest").write_text("step-000009")
    with pytest.raises(InputError, match="not a complete checkpoint"):
        latest_checkpoint(tmp_path)


def test_seed_everything_repeats_draws():
    seed_everything(3)
    a = (torch.rand(2), np.random.rand(), random.random())
    seed_everything(3)
    b = (torch.rand(2), np.random.rand(), random.random())
    assert torch.equal(a[0], b[0]) and a[1:] == b[1:]
