"""attribution.failure_attribution: a planned row's failures split by its own policy's outcome on
the oracle's keyframes in the same scenes, by hand."""

from __future__ import annotations

import pytest

from world_model.policy.attribution import failure_attribution, format_failure_attribution


def _row(per_task: dict) -> dict:
    return {"tasks": {t: {"per_episode": eps} for t, eps in per_task.items()}}


def test_failures_split_into_the_world_models_and_the_inverse_dynamics():
    policies = {"pointnet_id (oracle keyframes)": _row({"a": [True, True, False, False], "b": [True, False]}),
                "4dwm": _row({"a": [True, False, False, True], "b": [False, False]}),
                "image_bc": _row({"a": [False] * 4, "b": [False] * 2})}
    world_models = {"4dwm": {"run": "wm", "policy": "pointnet_id"},
                    "unipi": {"run": "wm_rgb", "policy": "image_id"}}      # its oracle row was not evaluated
    attribution = {"4dwm": {"a": [{"chamfer_mm": 2.0, "gripper_mm": 1.0}, {"chamfer_mm": 9.0, "gripper_mm": None},
                                  {"chamfer_mm": 7.0, "gripper_mm": 5.0}, {"chamfer_mm": 4.0, "gripper_mm": 3.0}],
                            "b": [{"chamfer_mm": 11.0, "gripper_mm": 8.0}, {"chamfer_mm": 1.0, "gripper_mm": 1.0}]}}
    t = failure_attribution(policies, world_models, ["a", "b"], attribution)
    assert list(t) == ["4dwm"]
    row = t["4dwm"]
    assert row["oracle_row"] == "pointnet_id (oracle keyframes)"
    # a: episode 1 failed where the oracle row won (world model), 2 failed with it (ID), 3 won where it lost
    assert row["tasks"]["a"] == {"episodes": 4, "failures": 2, "world_model": 1, "inverse_dynamics": 1, "rescued": 1}
    assert row["tasks"]["b"] == {"episodes": 2, "failures": 2, "world_model": 1, "inverse_dynamics": 1, "rescued": 0}
    assert (row["episodes"], row["failures"], row["world_model"], row["inverse_dynamics"], row["rescued"]) == (6, 4, 2, 2, 1)
    e = row["median_plan_errors_mm"]
    assert e["chamfer_success"] == 3.0 and e["chamfer_wm_failure"] == 10.0      # [2, 4] and [9, 11]
    assert e["gripper_success"] == 2.0 and e["gripper_wm_failure"] == 8.0       # [1, 3] and [8] (None left out)
    text = format_failure_attribution(t)
    assert "| 4dwm | 6 | 4 | 2 | 2 | 1 | 3.0 / 10.0 | 2.0 / 8.0 |" in text


def test_without_plan_errors_and_with_mismatched_seeds():
    policies = {"x (oracle keyframes)": _row({"a": [True]}), "4dwm (x)": _row({"a": [False]})}
    t = failure_attribution(policies, {"4dwm (x)": {"policy": "x"}}, ["a"])
    assert t["4dwm (x)"]["world_model"] == 1 and t["4dwm (x)"]["median_plan_errors_mm"]["chamfer_success"] is None
    assert "| - / - |" in format_failure_attribution(t)
    policies["4dwm (x)"] = _row({"a": [False, True]})
    with pytest.raises(ValueError, match="not the same seeds"):
        failure_attribution(policies, {"4dwm (x)": {"policy": "x"}}, ["a"])
