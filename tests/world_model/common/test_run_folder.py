"""world_model/common/run_folder.py: every kind of run opens the same way, and a folder of one kind
opened as another, an empty folder or non-finite weights end in the same kind of named error."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import pytest
import torch

from dataengine.errors import InputError
from dataengine.models.checkpoint import latest_checkpoint, save_checkpoint
from world_model.common.run_folder import KINDS, open_run
from world_model.diffusion import run_config as diffusion_runs
from world_model.eval.baselines import frame_estimator_config as estimator_runs
from world_model.pointe import run_config as pointe_runs
from world_model.policy import run_config as policy_runs


def _estimator_run(folder: Path) -> Path:
    from world_model.eval.baselines.frame_estimator import FrameEstimatorConfig, FrameNet

    cfg = FrameEstimatorConfig(channels=4)
    save_checkpoint(folder, 1, {"model": FrameNet(cfg.channels).state_dict()},
                    {"frame_estimator": asdict(cfg), "data": "ds", "parameters": 1}, {"step": 1})
    return folder


def _pointe_run(folder: Path) -> Path:
    from world_model.pointe.model import PointE4D, PointEConfig
    from world_model.pointe.train import PointETrainConfig

    cfg = PointETrainConfig(model=PointEConfig(points=16, width=32, layers=1, heads=2))
    save_checkpoint(folder, 1, {"model": PointE4D(cfg.model).state_dict()},
                    {"pointe": asdict(cfg), "normaliser": {"centre": [0.0, 0.0, 0.5], "scale": 0.2}}, {"step": 1})
    return folder


def test_every_kind_of_run_is_registered_by_its_config_module():
    assert {KINDS[k] for k in ("world-model", "policy", "4D Point-E", "frame-estimator")} == {
        diffusion_runs.RUN_KIND, policy_runs.RUN_KIND, pointe_runs.RUN_KIND, estimator_runs.RUN_KIND}


def test_a_run_opens_with_its_typed_config_and_checked_tensors(tmp_path):
    opened = open_run(_estimator_run(tmp_path / "fe"), estimator_runs.RUN_KIND)
    assert opened.checkpoint == latest_checkpoint(tmp_path / "fe") and opened.state["step"] == 1
    assert opened.typed.frame_estimator.channels == 4 and set(opened.tensors) == {"model"}


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_a_folder_without_checkpoints_names_the_run_and_the_kind(tmp_path, kind):
    with pytest.raises(InputError, match=f"{tmp_path}: not a {kind} run folder \\(no checkpoint"):
        open_run(tmp_path, KINDS[kind])


@pytest.mark.parametrize("make, kind, other", [
    (_estimator_run, pointe_runs.RUN_KIND, "frame-estimator"),
    (_pointe_run, estimator_runs.RUN_KIND, "4D Point-E"),
    (_pointe_run, diffusion_runs.RUN_KIND, "4D Point-E"),
    (_estimator_run, policy_runs.RUN_KIND, "frame-estimator"),
])
def test_a_run_of_another_kind_is_named_as_what_it_is(tmp_path, make, kind, other):
    run = make(tmp_path / "run")
    with pytest.raises(InputError) as err:
        open_run(run, kind)
    assert str(err.value) == f"{latest_checkpoint(run)}: not a {kind.title} checkpoint (a {other} checkpoint)"


def test_non_finite_weights_are_refused_for_every_kind(tmp_path):
    """Not only the world model's: a frame estimator whose training diverged does not load either."""
    from safetensors.torch import load_file, save_file

    run = _estimator_run(tmp_path / "fe")
    path = latest_checkpoint(run) / "model.safetensors"
    state = load_file(str(path))
    name = sorted(state)[0]
    state[name] = torch.full_like(state[name], float("inf"))
    save_file(state, str(path))
    with pytest.raises(InputError, match=f"{path}: tensor {name} holds NaN or inf"):
        open_run(run, estimator_runs.RUN_KIND)
