"""`policy evaluate --ensemble RUN RUN`: several training seeds of one model as one policy, on real
runs trained here; runs that are not one model are refused with exit 2."""

from __future__ import annotations

import json

import numpy as np

from world_model.cli import main


def _train(data, out, seed, model="pointnet_id"):
    extra = ["--points", "64"] if model == "pointnet_id" else []
    assert main(["policy", "train", str(data), "--model", model, "--preset", "tiny", "--out", str(out),
                 "--max-steps", "3", "--cameras", "front", "--seed", str(seed), "--quiet", *extra]) == 0


def test_ensemble_acts_on_every_members_outputs(pick_demos, tmp_path):
    from world_model.policy.demos import load_demos
    from world_model.policy.ensemble import EnsemblePolicy
    from world_model.policy.run_folder import load_policy

    _train(pick_demos, tmp_path / "s0", 0)
    _train(pick_demos, tmp_path / "s1", 1)
    a, b = load_policy(tmp_path / "s0"), load_policy(tmp_path / "s1")
    ens = EnsemblePolicy([a, b])
    assert ens.name == "pointnet_id/ensemble-2" and ens.needs_future
    demo = load_demos(str(pick_demos), ["front"])[0]
    now, future = demo.states[0], demo.states[1]

    def act(policy):
        return policy.act(now, future, demo.instruction, np.random.default_rng(7))

    assert np.array_equal(act(ens), act(ens))                        # deterministic per rng seed
    assert act(ens).shape == (7,) and not np.allclose(act(ens)[:3], act(a)[:3])
    assert np.allclose(act(EnsemblePolicy([a, a]))[:3], act(a)[:3], atol=0.05)   # one model twice: itself, about


def test_evaluate_ensemble_row_and_refusals(pick_demos, tmp_path, capsys):
    _train(pick_demos, tmp_path / "s0", 0)
    _train(pick_demos, tmp_path / "s1", 1)
    _train(pick_demos, tmp_path / "bc", 0, model="image_bc")
    out = tmp_path / "eval.json"
    assert main(["policy", "evaluate", "--ensemble", str(tmp_path / "s0"), str(tmp_path / "s1"), "--tasks",
                 "pick_and_place", "--episodes", "1", "--json", str(out), "--quiet"]) == 0
    doc = json.loads(out.read_text())
    assert set(doc["policies"]) == {"keyframe_replay", "pointnet_id/ensemble-2 (oracle keyframes)"}
    capsys.readouterr()
    assert main(["policy", "evaluate", "--ensemble", str(tmp_path / "s0"), str(tmp_path / "bc"), "--episodes",
                 "1", "--quiet"]) == 2
    assert "differ in model" in capsys.readouterr().err
    assert main(["policy", "evaluate", "--ensemble", str(tmp_path / "s0"), "--episodes", "1", "--quiet"]) == 2
    assert "at least two" in capsys.readouterr().err
    assert main(["policy", "evaluate", "--episodes", "1", "--quiet"]) == 2
