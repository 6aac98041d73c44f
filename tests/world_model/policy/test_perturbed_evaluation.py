"""`world-model policy evaluate --perturb FACTOR`: the expert's (oracle) scene and the evaluation
environment's scene carry the same factor beyond its training range, so both show one scene; an
unknown factor exits 2 before any run loads."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import dataengine.envs  # noqa: F401  (registers the environments)
from world_model.cli import main
from world_model.policy.oracle import record_expert

TASK, SEED, SIZE = "pick_and_place", 3, 32


def _first_rgb(perturb):
    oracle = record_expert(TASK, SEED, ["front"], SIZE, SIZE, perturb)
    env = gym.make(f"dataengine/{TASK}-v0", cameras=("front",), height=SIZE, width=SIZE, control="keyframe",
                   perturb=perturb)
    obs, _ = env.reset(seed=oracle.attempt_seed)
    env.close()
    return oracle.states[0].views["front"].rgb, obs["cameras"]["front"]["rgb"]


@pytest.mark.parametrize("factor", ["lighting", "distractors"])
def test_oracle_and_environment_show_one_perturbed_scene(factor):
    oracle_rgb, env_rgb = _first_rgb(factor)
    plain_rgb, _ = _first_rgb(None)
    np.testing.assert_array_equal(oracle_rgb, env_rgb)             # one scene, the factor in both
    assert np.abs(oracle_rgb.astype(int) - plain_rgb.astype(int)).mean() > 1.0   # and it shows


def test_evaluate_records_the_factor_and_refuses_an_unknown_one(pick_demos, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["policy", "train", str(pick_demos), "--model", "pointnet_id", "--preset", "tiny", "--out",
                 str(run), "--max-steps", "2", "--cameras", "front", "--points", "64", "--quiet"]) == 0
    assert main(["policy", "evaluate", str(run), "--episodes", "1", "--perturb", "gravity"]) == 2
    err = capsys.readouterr().err
    assert "--perturb" in err and "gravity" in err and "lighting" in err
    out = tmp_path / "eval.json"
    assert main(["policy", "evaluate", str(run), "--tasks", TASK, "--episodes", "1", "--perturb", "lighting",
                 "--json", str(out), "--quiet"]) == 0
    doc = json.loads(out.read_text())
    assert doc["perturb"] == "lighting" and doc["policies"]["keyframe_replay"]["tasks"][TASK]["episodes"] == 1
