"""benchmarks/policy.py's bookkeeping: the per-task evaluation JSONs merged into one table, the
targets judged per 4D row, and the training jobs it plans (pure functions, no training here)."""

from __future__ import annotations

import argparse
import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]


def _bench():
    spec = importlib.util.spec_from_file_location("policy_benchmark", ROOT / "benchmarks" / "policy.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _doc(task: str, rows: dict) -> dict:
    return {"policies": {r: {"tasks": {task: {"success_rate": k / 10, "successes": k, "episodes": 10}}}
                         for r, k in rows.items()},
            "future_keyframes": "oracle", "eval_seeds": {task: list(range(10))}, "episodes": 10}


def test_merge_and_targets(tmp_path):
    b = _bench()
    docs = [_doc("open_jar", {b.REPLAY_ROW: 10, b.ID_ROW: 9, b.PER_TASK_ROW: 8, b.ID2D_ROW: 5, b.BC_ROW: 1}),
            _doc("lid_off", {b.REPLAY_ROW: 10, b.ID_ROW: 10, b.PER_TASK_ROW: 10, b.ID2D_ROW: 2, b.BC_ROW: 3})]
    merged = b.merge_evaluations(docs, tmp_path)
    assert json.loads((tmp_path / "evaluate.json").read_text()) == merged
    assert set(merged["policies"][b.ID_ROW]["tasks"]) == {"open_jar", "lid_off"}
    assert set(merged["eval_seeds"]) == {"open_jar", "lid_off"}
    t = b.check_targets(merged["policies"], ["open_jar", "lid_off"])
    assert t["per_task"][b.ID_ROW]["open_jar"]["met"] and not t["per_task"][b.PER_TASK_ROW]["open_jar"]["met"]
    assert t["ordering_holds"]                                 # 0.95 > 0.35 > 0.2
    assert any("per-task" in line and "met on 1 of 2" in line for line in t["lines"])


def test_training_jobs_split_the_per_task_model(tmp_path):
    b = _bench()
    args = argparse.Namespace(models=["pointnet_id", "pointnet_id_per_task", "image_bc"], tasks=["a", "b", "c"],
                              jobs=2, steps=100, per_task_steps=50, ensemble=3, seed=0, preset="tiny", noise=0.02,
                              lead_frames=2, executions=1, no_world_model=True,
                              id_on_predictions=False)
    jobs = dict(b.train_jobs(args, tmp_path))
    assert set(jobs) == {"pointnet_id", "pointnet_id_per_task_0", "pointnet_id_per_task_1", "image_bc",
                         "pointnet_id_seed1", "pointnet_id_seed2"}
    chunk0 = jobs["pointnet_id_per_task_0"]
    assert chunk0[chunk0.index("--tasks") + 1:] == ["a", "c"] and "--per-task" in chunk0
    assert chunk0[chunk0.index("--out") + 1] == str(tmp_path / "run_pointnet_id_per_task")
    assert jobs["pointnet_id_seed2"][jobs["pointnet_id_seed2"].index("--seed") + 1] == "2"
    policies = b.evaluate_policies(args, tmp_path)
    assert policies[policies.index("--ensemble") + 1:] == [str(tmp_path / f"run_pointnet_id{s}")
                                                          for s in ("", "_seed1", "_seed2")]
    assert not any("--cross-executions" in c for c in jobs.values())


def test_executions_share_scenes_and_train_the_id_models_across_them(tmp_path):
    b = _bench()
    one, two = b.demo_recipe(["a", "b"], 5, 64, 3, 0.005), b.demo_recipe(["a", "b"], 5, 64, 3, 0.005, executions=2)
    assert [s["name"] for s in one["sources"]] == ["panda"] and "scene_seed" not in one["sources"][0]["params"]
    seeds = {s["params"]["scene_seed"] for s in two["sources"]}
    assert len(two["sources"]) == 2 and len(seeds) == 1 and seeds.pop() == b.SCENE_SEED_BASE + 300_000
    assert sorted(s["params"]["noise_seed"] for s in two["sources"]) == [1, 2]
    args = argparse.Namespace(models=["pointnet_id", "image_id", "image_bc"], tasks=["a"], jobs=1, steps=10,
                              per_task_steps=5, ensemble=0, seed=0, preset="tiny", noise=0.02, lead_frames=2,
                              executions=2, no_world_model=True, id_on_predictions=False)
    jobs = dict(b.train_jobs(args, tmp_path))
    assert "--cross-executions" in jobs["pointnet_id"] and "--cross-executions" in jobs["image_id"]
    assert "--cross-executions" not in jobs["image_bc"]

