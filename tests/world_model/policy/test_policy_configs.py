"""Typed policy configs (base.PolicyConfig, protocol.REGISTRY): a model registered from outside
trains through the unchanged trainer and `policy train` and loads back; unknown fields and values
out of bounds are refused by name; configs in the layout written before typed configs still load."""

from __future__ import annotations

import json
from typing import ClassVar, Literal

import numpy as np
import pytest
import torch

from dataengine.errors import InputError
from world_model.cli import main
from world_model.policy.actions import OUT_DIM
from world_model.policy.base import Flag, PolicyConfig, PolicyModule, Size, Sized
from world_model.policy.mlp import mlp
from world_model.policy.protocol import REGISTRY, make_policy, policy_config, policy_name
from world_model.policy.text import TEXT_DIM


class MeanColourConfig(PolicyConfig):
    """A toy model: the first camera's mean colour and the instruction, through a small MLP."""
    presets: ClassVar[dict] = {"tiny": {"hidden": 8}, "cpu": {"hidden": 16}, "paper": {"hidden": 32}}

    model: Literal["mean_colour"] = "mean_colour"
    hidden: Size | None = Sized("the MLP's hidden width")
    gain: float = Flag(1.0, "scale of the colour feature", gt=0, le=100)

    def build(self) -> MeanColour:
        return MeanColour(self.camera, **self.sizes(), gain=self.gain)


class MeanColour(PolicyModule):
    needs_future = False

    def __init__(self, camera: str, hidden: int, gain: float):
        super().__init__()
        self.camera, self.gain = camera, gain
        self.head = mlp(3 + TEXT_DIM, hidden, OUT_DIM, layers=2)

    def inputs(self, now, future, rng, train: bool) -> dict:
        return {"colour": torch.from_numpy(np.stack([s.image(self.camera).mean(axis=(1, 2)) for s in now]))}

    def forward(self, inputs: dict, text: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([inputs["colour"] * self.gain, text], dim=1))


@pytest.fixture
def toy_registered(monkeypatch):
    monkeypatch.setitem(REGISTRY, MeanColourConfig.name(), MeanColourConfig)


def _train(data, out, *flags) -> int:
    return main(["policy", "train", str(data), "--out", str(out), "--max-steps", "3", "--cameras", "front",
                 "--quiet", *flags])


def test_a_registered_model_trains_through_the_cli_and_loads(toy_registered, pick_demos, tmp_path):
    from world_model.policy.demos import load_demos
    from world_model.policy.run_folder import load_policy

    flags = ["--model", "mean_colour", "--preset", "tiny", "--gain", "2", "--set", "hidden=4"]
    assert _train(pick_demos, tmp_path / "a", *flags) == 0
    stored = json.loads((tmp_path / "a" / "config.json").read_text())["policy"]
    assert stored == {"model": "mean_colour", "preset": "tiny", "camera": "front", "noise": 0.2, "gain": 2.0,
                      "hidden": 4}
    policy = load_policy(tmp_path / "a")
    assert isinstance(policy.model, MeanColour) and policy.name == "mean_colour"
    assert policy.model.gain == 2.0 and policy.model.head[0].out_features == 4
    state = load_demos(pick_demos, ["front"])[0].states[0]
    action = policy.act(state, None, "pick up the cube", np.random.default_rng(0))
    assert action.shape == (7,) and np.isfinite(action).all()
    assert _train(pick_demos, tmp_path / "b", *flags) == 0                  # the same seed: the same weights
    weights = [(tmp_path / r / "checkpoints" / "step-000003" / "model.safetensors").read_bytes() for r in "ab"]
    assert weights[0] == weights[1]


def test_a_models_own_option_is_refused_for_another_model(toy_registered, tmp_path, capsys):
    assert _train(tmp_path, tmp_path / "r", "--model", "image_bc", "--gain", "2") == 2
    assert "--gain applies to --model mean_colour only" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("cfg, needle", [
    ({"model": "image_bc", "head": "vote"}, "head: Extra inputs are not permitted"),
    ({"model": "pointnet_id", "colour": 1}, "colour: Extra inputs are not permitted"),
    ({"model": "pointnet_id", "points": 0}, "points: Input should be greater than or equal to 1"),
    ({"model": "pointnet_id", "widths": [32, 10**6]}, "widths[1]: Input should be less than or equal to 4096"),
    ({"model": "image_id", "noise": -0.1}, "noise: Input should be greater than or equal to 0"),
    ({"model": "image_bc", "preset": "huge"}, "preset 'huge' unknown for image_bc"),
    ({"model": "gpt"}, "model: 'gpt' is not a policy model"),
])
def test_unknown_fields_and_values_out_of_bounds_are_refused_by_name(cfg, needle):
    with pytest.raises(InputError) as err:
        make_policy(cfg)
    assert str(err.value).startswith("policy config: ") and needle in str(err.value), str(err.value)


@pytest.mark.parametrize("flags, needle", [
    (["--model", "pointnet_id", "--points", "0"], "--model pointnet_id: points: Input should be greater"),
    (["--model", "image_bc", "--set", "colour=1"], "--model image_bc: colour: Extra inputs"),
    (["--model", "pointnet_id", "--set", "widths=[0]"], "widths[0]: Input should be greater"),
    (["--model", "pointnet_id", "--set", "refine_points=1e400"], "refine_points: not a finite number"),
    (["--model", "pointnet_id", "--set", "points=3"], "--set points: give it as --points"),
    (["--model", "image_bc", "--set", "noise"], "--set 'noise': expected FIELD=VALUE"),
    (["--model", "image_bc", "--no-change"], "--no-change applies to --model pointnet_id only"),
])
def test_policy_train_refuses_bad_config_fields_by_name(tmp_path, capsys, flags, needle):
    assert _train(tmp_path, tmp_path / "r", *flags) == 2
    assert needle in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_set_gives_any_field_without_an_option(pick_demos, tmp_path):
    from world_model.policy.run_folder import load_policy

    assert _train(pick_demos, tmp_path / "r", "--model", "pointnet_id", "--preset", "tiny", "--points", "32",
                  "--set", "widths=[8,16]", "--set", "hidden=16", "--set", "refine_points=40", "--max-steps", "1") == 0
    model = load_policy(tmp_path / "r").model
    assert model.encoder.net[-1].out_features == 16 and model.head[0].out_features == 16
    assert model.points == 32 and model.refine_points == 40


# configs as `policy train` wrote them before typed configs: camera for every model, --points for
# any model, null read as unset
OLD_LAYOUT = [
    ({"camera": "front", "model": "pointnet_id", "noise": 0.2, "points": 64, "preset": "tiny", "anchor": True},
     "pointnet_id/anchor"),
    ({"camera": "front", "change": False, "head": "global", "model": "pointnet_id", "noise": 0.2, "preset": "tiny"},
     "pointnet_id/global/no-change"),
    ({"camera": "front", "model": "image_bc", "noise": 0.1, "points": 128, "preset": "tiny"}, "image_bc"),
    ({"camera": "front", "model": "image_id", "preset": "tiny", "proprio": False, "head": None}, "image_id/no-proprio"),
]


@pytest.mark.parametrize("policy, name", OLD_LAYOUT, ids=[n for _, n in OLD_LAYOUT])
def test_run_folders_in_the_layout_before_typed_configs_load(tmp_path, policy, name):
    from world_model.policy.actions import ActionCodec
    from world_model.policy.run_folder import load_policy, save_run

    torch.manual_seed(0)
    model = make_policy(policy)
    config = {"policy": policy, "codec": ActionCodec([0.5, 0.0, 0.2], [0.1, 0.1, 0.1], True).to_dict(),
              "cameras": ["front"], "height": 32, "width": 32, "tasks": ["pick_and_place"], "seed": 0}
    save_run(tmp_path / "old", 1, model, config, [])
    loaded = load_policy(tmp_path / "old")
    assert loaded.name == name == policy_name(policy)
    for (key, a), b in zip(model.state_dict().items(), loaded.model.state_dict().values()):
        assert torch.equal(a, b), key


def test_configs_store_only_what_was_set():
    cfg = policy_config({"model": "pointnet_id", "preset": "tiny", "points": 64, "head": None})
    assert cfg.stored() == {"model": "pointnet_id", "preset": "tiny", "points": 64}
    assert cfg.sizes() == {"points": 64, "widths": (32, 64, 128), "hidden": 128}
    assert cfg.head == "vote" and cfg.change and not cfg.anchor
    from world_model.policy.pointnet import PointNetIDConfig

    assert PointNetIDConfig(points=8).stored() == {"model": "pointnet_id", "points": 8}     # built in Python
