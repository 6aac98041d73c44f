"""`policy train --per-task` (one model per task, RUN/<task>/) and its evaluation as one policy,
on a real two-task dataset: each task's model is exactly the one `--tasks T` trains on that task
alone, and the per-task run acts on each task with that task's own model."""

from __future__ import annotations

import json

from world_model.cli import main

TINY = ["--model", "pointnet_id", "--preset", "tiny", "--max-steps", "3", "--cameras", "front", "--points", "64",
        "--quiet"]


def test_per_task_models_are_the_tasks_own(two_task_demos, tmp_path):
    from world_model.policy.per_task import PerTaskPolicy, load_run

    run, alone = tmp_path / "per_task", tmp_path / "alone"
    assert main(["policy", "train", str(two_task_demos), *TINY, "--per-task", "--out", str(run)]) == 0
    assert sorted(p.name for p in run.iterdir()) == ["pick_and_place", "push_button"]
    configs = {t: json.loads((run / t / "config.json").read_text()) for t in ("pick_and_place", "push_button")}
    assert all(c["tasks"] == [t] and c["train"]["episodes"] == 1 for t, c in configs.items())
    assert not set(configs["pick_and_place"]["train_seeds"]) & set(configs["push_button"]["train_seeds"])
    assert main(["policy", "train", str(two_task_demos), *TINY, "--tasks", "push_button", "--out", str(alone)]) == 0
    weights = "checkpoints/step-000003/model.safetensors"
    assert (run / "push_button" / weights).read_bytes() == (alone / weights).read_bytes()
    assert (run / "pick_and_place" / weights).read_bytes() != (alone / weights).read_bytes()
    policy = load_run(run)
    assert isinstance(policy, PerTaskPolicy) and policy.name == "pointnet_id/per-task"
    assert policy.for_task("push_button").config["tasks"] == ["push_button"]
    assert sorted(policy.config["train_seeds"]) == sorted(sum((c["train_seeds"] for c in configs.values()), []))


def test_per_task_run_evaluates_as_one_row(two_task_demos, tmp_path, capsys):
    run, shared = tmp_path / "per_task", tmp_path / "shared"
    assert main(["policy", "train", str(two_task_demos), *TINY, "--per-task", "--out", str(run)]) == 0
    assert main(["policy", "train", str(two_task_demos), *TINY, "--out", str(shared)]) == 0
    out = tmp_path / "eval.json"
    assert main(["policy", "evaluate", str(run), str(shared), "--episodes", "1", "--json", str(out), "--quiet"]) == 0
    doc = json.loads(out.read_text())
    assert set(doc["policies"]) == {"keyframe_replay", "pointnet_id/per-task (oracle keyframes)",
                                    "pointnet_id (oracle keyframes)"}
    assert set(doc["policies"]["pointnet_id/per-task (oracle keyframes)"]["tasks"]) == {"pick_and_place",
                                                                                         "push_button"}
    capsys.readouterr()
    assert main(["policy", "evaluate", str(run), "--tasks", "open_jar", "--episodes", "1", "--quiet"]) == 2
    assert "open_jar" in capsys.readouterr().err                        # no model of that task
    assert main(["policy", "evaluate", str(shared), str(shared), "--episodes", "1", "--quiet"]) == 2
    assert "same table row" in capsys.readouterr().err


def test_tasks_without_episodes_exit_2(two_task_demos, tmp_path, capsys):
    assert main(["policy", "train", str(two_task_demos), *TINY, "--tasks", "open_jar", "--out",
                 str(tmp_path / "r")]) == 2
    assert "open_jar" in capsys.readouterr().err and not (tmp_path / "r").exists()
    assert main(["policy", "train", str(two_task_demos), *TINY, "--tasks", "push_button", "open_jar", "--out",
                 str(tmp_path / "r")]) == 2
    assert "open_jar" in capsys.readouterr().err and not (tmp_path / "r").exists()
