"""benchmarks/policy.py's world-model rows: the keyframe world models trained as jobs beside the
policies, `policy evaluate --world-model` options, the attribution merged over the per-task
documents and the issue's targets for 4dwm (pure functions, no training here)."""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]


def _bench():
    spec = importlib.util.spec_from_file_location("policy_benchmark_wm", ROOT / "benchmarks" / "policy.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _args(**kw):
    base = dict(models=["pointnet_id", "image_id", "image_bc"], tasks=["a"], jobs=2, steps=10, per_task_steps=5,
                ensemble=0, seed=4, preset="tiny", noise=0.02, lead_frames=2, executions=1, no_world_model=False,
                wm_preset="tiny", wm_train_steps=7, wm_frames=9, wm_sample_steps=3, replan=False,
                id_on_predictions=False)
    return argparse.Namespace(**{**base, **kw})


def test_keyframe_world_models_are_training_jobs(tmp_path):
    b = _bench()
    jobs = b.train_jobs(_args(), tmp_path)
    assert [label for label, _ in jobs[:2]] == ["wm_rgbdn", "wm_rgb"]          # the longest first
    rgbdn, rgb = dict(jobs)["wm_rgbdn"], dict(jobs)["wm_rgb"]
    assert rgbdn[rgbdn.index("--keyframes") + 1] == "9" and rgbdn[rgbdn.index("--max-steps") + 1] == "7"
    assert rgbdn[rgbdn.index("--modalities") + 1:rgbdn.index("--preset")] == ["rgb", "depth", "normal"]
    assert rgb[rgb.index("--modalities") + 1:rgb.index("--preset")] == ["rgb"] and "--resume" in rgb
    assert rgb[rgb.index("--out") + 1] == str(tmp_path / "wm_rgb") and rgb[rgb.index("--seed") + 1] == "4"
    assert b.world_model_arguments(_args(replan=True), tmp_path) == [
        "--world-model", str(tmp_path / "wm_rgbdn"), str(tmp_path / "wm_rgb"), "--wm-steps", "3", "--replan"]
    # only the world models whose policy is trained, none when asked
    assert b.world_models(_args(models=["pointnet_id", "image_bc"])) == ["wm_rgbdn"]
    assert b.world_model_arguments(_args(no_world_model=True), tmp_path) == []
    assert not {"wm_rgbdn", "wm_rgb"} & set(dict(b.train_jobs(_args(no_world_model=True), tmp_path)))


def test_id_on_predictions_trains_after_the_world_models_on_their_plans(tmp_path):
    b = _bench()
    assert b.predicted_future_jobs(_args(), tmp_path) == []
    jobs = b.predicted_future_jobs(_args(id_on_predictions=True), tmp_path)
    assert [(label, out) for label, out, _ in jobs] == [("pointnet_id_wm_futures", "run_pointnet_id_wm_futures"),
                                                        ("image_id_wm_futures", "run_image_id_wm_futures")]
    pn = jobs[0][2]
    assert pn[pn.index("--predicted-futures") + 1] == str(tmp_path / "wm_rgbdn") and pn[pn.index("--wm-steps") + 1] == "3"
    assert pn[pn.index("--model") + 1] == "pointnet_id" and pn[pn.index("--out") + 1] == str(tmp_path / jobs[0][1])
    assert jobs[1][2][jobs[1][2].index("--predicted-futures") + 1] == str(tmp_path / "wm_rgb")
    # evaluated in a process of their own: the models' evaluation command stays what it was without them
    groups = b.evaluation_groups(_args(id_on_predictions=True), tmp_path)
    trained = [c for _, c in b.train_jobs(_args(), tmp_path)]
    assert groups == [("", b.evaluate_policies(_args(), tmp_path), trained),
                      ("_wm_futures", [str(tmp_path / "run_pointnet_id_wm_futures"),
                                       str(tmp_path / "run_image_id_wm_futures")],
                       trained + [c for _, _, c in jobs])]
    assert b.evaluation_groups(_args(), tmp_path) == groups[:1]
    assert b.predicted_future_jobs(_args(id_on_predictions=True, no_world_model=True), tmp_path) == []
    # not among the first jobs: they need the world models trained first
    assert not any("--predicted-futures" in c for _, c in b.train_jobs(_args(id_on_predictions=True), tmp_path))


def _doc(task: str, rows: dict) -> dict:
    return {"policies": {r: {"tasks": {task: {"success_rate": k / 10, "successes": k, "episodes": 10}}}
                         for r, k in rows.items()},
            "future_keyframes": "oracle", "eval_seeds": {task: list(range(10))}, "episodes": 10,
            "planned_keyframes": "predicted", "replan": False, "world_models": {"4dwm": {"run": "wm_rgbdn"}},
            "attribution": {"4dwm": {task: [{"seed": 1, "chamfer_mm": 2.0}]}}}


def test_attribution_is_merged_and_the_world_model_targets_judged(tmp_path):
    b = _bench()
    rows = {b.REPLAY_ROW: 10, b.ID_ROW: 9, b.ID2D_ROW: 5, b.BC_ROW: 1, b.WM_ROW: 6, b.UNIPI_ROW: 3}
    merged = b.merge_evaluations([_doc("open_jar", rows), _doc("lid_off", {**rows, b.WM_ROW: 4})], tmp_path)
    assert set(merged["attribution"]["4dwm"]) == {"open_jar", "lid_off"}
    assert merged["world_models"] == {"4dwm": {"run": "wm_rgbdn"}} and merged["replan"] is False
    later = _doc("open_jar", {"4dwm (pointnet_id/wm-futures)": 7})      # another evaluation group's document
    later["world_models"] = {"4dwm (pointnet_id/wm-futures)": {"run": "wm_rgbdn", "policy": "pointnet_id/wm-futures"}}
    both = b.merge_evaluations([_doc("open_jar", rows), later], tmp_path)
    assert set(both["world_models"]) == {"4dwm", "4dwm (pointnet_id/wm-futures)"}
    assert both["policies"]["4dwm (pointnet_id/wm-futures)"]["tasks"]["open_jar"]["successes"] == 7
    assert both["policies"][b.WM_ROW]["tasks"]["open_jar"]["successes"] == 6
    t = b.check_targets(merged["policies"], ["open_jar", "lid_off"])
    wm = t["world_model"]
    assert wm["means"] == {"4dwm": 0.5, "unipi": 0.3} and wm["ordering_holds"]      # 0.5 > 0.3 > 0.1
    assert wm["half_of_oracle"]                                                     # 0.5 >= 0.5 x 0.9
    low = b.check_targets(b.merge_evaluations([_doc("open_jar", {**rows, b.WM_ROW: 2})], tmp_path)["policies"],
                          ["open_jar"])["world_model"]
    assert not low["ordering_holds"] and not low["half_of_oracle"]                  # 0.2 < 0.3; 0.2 < 0.45
    # with --id-on-predictions the rows on the retrained inverse dynamics are judged against their own oracle row
    trained = b.merge_evaluations([_doc("open_jar", {**rows, b.WMF_ROW: 4, b.UNIPIF_ROW: 2, b.IDF_ROW: 7})],
                                  tmp_path)["policies"]
    wmf = b.check_targets(trained, ["open_jar"])["world_model"]["wm_futures"]
    assert wmf["means"] == {b.WMF_ROW: 0.4, b.UNIPIF_ROW: 0.2} and wmf["oracle"] == {b.IDF_ROW: 0.7}
    assert wmf["ordering_holds"] and wmf["half_of_oracle"]                          # 0.4 > 0.2 > 0.1; 0.4 >= 0.35
    assert not b.check_targets({**trained, b.IDF_ROW: trained[b.ID_ROW]}, ["open_jar"])["world_model"][
        "wm_futures"]["half_of_oracle"]                                             # 0.4 < 0.45
    oracle_only = {r: merged["policies"][r] for r in (b.REPLAY_ROW, b.ID_ROW)}
    assert "world_model" not in b.check_targets(oracle_only, ["open_jar"])


def test_resume_reuses_only_the_same_finished_command(tmp_path):
    b = _bench()
    command = ["/some/python", "-m", "world_model.cli", "policy", "train", "demos", "--max-steps", "10"]
    stem = tmp_path / "train_pointnet_id"
    assert not b.finished_before(stem, command)                  # never run
    b.mark_finished(stem, command)
    assert b.finished_before(stem, command)
    assert b.finished_before(stem, ["/another/python", *command[1:]])      # the interpreter does not count
    assert not b.finished_before(stem, command[:-1] + ["20"])              # another step count: run again
    (tmp_path / "train_pointnet_id.done").write_text("{not json")
    assert not b.finished_before(stem, command)
    # an evaluation is reused only on runs trained by the same commands: a world model trained
    # longer (--wm-train-steps) evaluates its rows again although the evaluate command is the same
    args = _args()
    evaluate = ["/some/python", "-m", "world_model.cli", "policy", "evaluate", "run_pointnet_id"]
    trained = b.evaluation_groups(args, tmp_path)[0][2]
    b.mark_finished(tmp_path / "evaluate_a", evaluate, trained)
    assert b.finished_before(tmp_path / "evaluate_a", evaluate, b.evaluation_groups(args, tmp_path)[0][2])
    longer = b.evaluation_groups(_args(wm_train_steps=70), tmp_path)[0][2]
    assert not b.finished_before(tmp_path / "evaluate_a", evaluate, longer)
    assert not b.finished_before(tmp_path / "evaluate_a", evaluate)
