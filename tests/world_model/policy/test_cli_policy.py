"""`world-model policy train` + `evaluate` end to end on one task x 2 episodes in the real
environment, and bad input exiting 2 with the file named."""

from __future__ import annotations

import json

import pytest

from world_model.cli import main


def test_train_then_evaluate(pick_demos, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["policy", "train", str(pick_demos), "--model", "pointnet_id", "--preset", "tiny", "--out",
                 str(run), "--max-steps", "3", "--cameras", "front", "--points", "64", "--quiet"]) == 0
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["policy"]["model"] == "pointnet_id" and cfg["train_seeds"] and cfg["height"] == 32
    assert cfg["train"]["lead_frames"] == 2                                    # the default: lead states on
    assert set(cfg["codec"]["yaw_ranges"]) == {"pick_and_place"}             # the task's top-down yaws
    assert (run / "checkpoints" / "step-000003" / "model.safetensors").is_file()
    out = tmp_path / "eval.json"
    assert main(["policy", "evaluate", str(run), "--tasks", "pick_and_place", "--episodes", "2", "--json",
                 str(out), "--videos", str(tmp_path / "videos"), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "| keyframe_replay |" in printed and "oracle" in printed
    doc = json.loads(out.read_text())
    rows = doc["policies"]
    assert set(rows) == {"keyframe_replay", "pointnet_id (oracle keyframes)"}
    entry = rows["keyframe_replay"]["tasks"]["pick_and_place"]
    assert entry["episodes"] == 2 and 0 <= entry["ci95"][0] <= entry["success_rate"] <= entry["ci95"][1]
    assert len(entry["per_episode"]) == 2 and sum(entry["per_episode"]) == entry["successes"]
    assert not set(doc["eval_seeds"]["pick_and_place"]) & set(cfg["train_seeds"])      # unseen scenes
    assert len(list((tmp_path / "videos").glob("*.mp4"))) == 4


def test_bad_input_exits_2(pick_demos, tmp_path, capsys):
    assert main(["policy", "train", str(tmp_path / "nope"), "--model", "image_bc", "--out", str(tmp_path / "r")]) == 2
    assert "nope" in capsys.readouterr().err and not (tmp_path / "r").exists()
    assert main(["policy", "train", str(pick_demos), "--model", "image_bc", "--out", str(tmp_path / "r"),
                 "--cameras", "wrist"]) == 2
    assert "wrist" in capsys.readouterr().err
    assert main(["policy", "train", str(pick_demos), "--model", "image_bc", "--preset", "huge",
                 "--out", str(tmp_path / "r")]) == 2
    assert main(["policy", "train", str(pick_demos), "--model", "image_bc", "--head", "global",
                 "--out", str(tmp_path / "r")]) == 2
    assert "pointnet_id only" in capsys.readouterr().err and not (tmp_path / "r").exists()
    assert main(["policy", "train", str(pick_demos), "--model", "image_bc", "--lead-frames", "-1",
                 "--out", str(tmp_path / "r")]) == 2
    assert "--lead-frames" in capsys.readouterr().err and not (tmp_path / "r").exists()
    assert main(["policy", "train", str(pick_demos), "--model", "pointnet_id", "--toggle-lead-frames", "-2",
                 "--out", str(tmp_path / "r")]) == 2
    assert "--toggle-lead-frames" in capsys.readouterr().err and not (tmp_path / "r").exists()
    assert main(["policy", "train", str(pick_demos), "--model", "pointnet_id", "--anchor", "--head", "global",
                 "--out", str(tmp_path / "r")]) == 2
    assert "--head vote" in capsys.readouterr().err and not (tmp_path / "r").exists()
    assert main(["policy", "evaluate", str(tmp_path), "--episodes", "1"]) == 2
    assert "not a policy run folder" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["policy", "train", str(pick_demos), "--model", "resnet", "--out", str(tmp_path / "r")])
    assert exc.value.code == 2


def test_no_proprio_is_stored_and_named(pick_demos, tmp_path):
    from world_model.policy.run_folder import load_policy

    run = tmp_path / "bc"
    assert main(["policy", "train", str(pick_demos), "--model", "image_bc", "--preset", "tiny", "--out", str(run),
                 "--max-steps", "2", "--cameras", "front", "--no-proprio", "--quiet"]) == 0
    assert json.loads((run / "config.json").read_text())["policy"]["proprio"] is False
    assert load_policy(run).name == "image_bc/no-proprio"


def test_anchor_and_toggle_leads_are_stored_and_named(pick_demos, tmp_path):
    from world_model.policy.run_folder import load_policy

    run = tmp_path / "id"
    assert main(["policy", "train", str(pick_demos), "--model", "pointnet_id", "--preset", "tiny", "--out", str(run),
                 "--max-steps", "2", "--cameras", "front", "--anchor", "--lead-frames", "1",
                 "--toggle-lead-frames", "3", "--quiet"]) == 0
    config = json.loads((run / "config.json").read_text())
    assert config["policy"]["anchor"] is True and config["train"]["toggle_lead_frames"] == 3
    policy = load_policy(run)
    assert policy.name == "pointnet_id/anchor" and policy.model.anchor

