"""How far a predicted plan is from the oracle's keyframes of the same scene, per episode, so a
failed episode reads as "the world model was wrong" or "the inverse dynamics was wrong".

The plan is compared with what the keyframe model was trained to predict for this scene: the
oracle's states (frame 0, then every keyframe) fitted to the run's F frames as its training clips
were (diffusion/keyframes.py fit_indices), frame 0 dropped; keyframe k of the plan against keyframe
k of that. Computed after the rollout, from the plan the policy acted on (the first one; with
--replan the later plans are not scored). Per keyframe:

- `chamfer_mm`: symmetric Chamfer L1 of the two state clouds (State.cloud(): the points the policy
  sees), millimetres; None where either cloud is empty (an RGB-only plan has none);
- `absrel`: depth AbsRel of the predicted metric depth against the oracle's, over the pixels valid
  in both, the mean over cameras; None where no pixel is;
- `gripper_mm`: where the oracle's cloud shows the gripper (at least GRIPPER_MIN_POINTS points above
  the table within GRIPPER_RADIUS of the expert's measured hand position), the median distance from
  those gripper points to the predicted cloud: how far the predicted scene is from having the
  gripper where the expert's was (a predicted cloud carries no hand pose to compare directly);
  None where the oracle's cloud does not show it.
The episode's entry holds each metric's mean over the keyframes that have it and the list per keyframe.
"""

from __future__ import annotations

import numpy as np

from .states import TABLE_TOP_Z, State

GRIPPER_RADIUS = 0.05         # metres around the measured hand position (the Panda hand is ~0.1 m wide)
GRIPPER_MIN_POINTS = 10


def plan_errors(plan: list[State], oracle_states: list[State], frames: int) -> dict:
    """The attribution entry of one episode (module docstring)."""
    from world_model.diffusion.keyframes import fit_indices

    target = [oracle_states[i] for i in fit_indices(len(oracle_states), frames)][1:]
    rows = [keyframe_errors(p, o) for p, o in zip(plan, target)]
    out = {"keyframes_compared": len(rows), "plan_keyframes": len(plan), "expert_keyframes": len(oracle_states) - 1}
    for name in ("chamfer_mm", "absrel", "gripper_mm"):
        values = [r[name] for r in rows if r[name] is not None]
        out[name] = float(np.mean(values)) if values else None
    out["per_keyframe"] = rows
    return out


def keyframe_errors(pred: State, oracle: State) -> dict:
    from world_model.common.metrics import chamfer_l1

    a, b = pred.cloud()[:, :3], oracle.cloud()[:, :3]
    chamfer = 1000 * chamfer_l1(a, b) if len(a) and len(b) else None
    return {"chamfer_mm": chamfer, "absrel": _absrel(pred, oracle), "gripper_mm": _gripper_mm(a, b, oracle.hand)}


def _absrel(pred: State, oracle: State) -> float | None:
    values = []
    for cam, o in oracle.views.items():
        p = pred.views[cam].depth
        ok = (p > 0) & (o.depth > 0) & np.isfinite(p) & np.isfinite(o.depth)
        if ok.any():
            values.append(float(np.mean(np.abs(p[ok] - o.depth[ok]) / o.depth[ok])))
    return float(np.mean(values)) if values else None


def _gripper_mm(pred_points: np.ndarray, oracle_points: np.ndarray, hand: np.ndarray | None) -> float | None:
    if hand is None or len(pred_points) == 0 or len(oracle_points) == 0:
        return None
    from scipy.spatial import cKDTree

    centre = np.asarray(hand, np.float64)[:3, 3]
    near = oracle_points[(np.linalg.norm(oracle_points - centre, axis=1) <= GRIPPER_RADIUS)
                         & (oracle_points[:, 2] > TABLE_TOP_Z + 0.01)]
    if len(near) < GRIPPER_MIN_POINTS:
        return None
    dist, _ = cKDTree(pred_points).query(near, k=1)
    return float(1000 * np.median(dist))


def failure_attribution(policies: dict, world_models: dict, tasks: list[str], attribution: dict | None = None) -> dict:
    """Who failed, per planned row: each failed episode of a planned row (world-model keyframes) is
    set beside the same scene's episode of its own policy on the oracle's keyframes (the row
    `POLICY (oracle keyframes)`, `world_models[row]["policy"]`). Where the oracle row succeeded the
    world model's keyframes explain the failure (`world_model`: the same policy in the same scene
    succeeded on the expert's); where it failed too the inverse dynamics does (`inverse_dynamics`).
    `rescued`: planned successes where the oracle row failed. With `attribution` (the evaluation's
    per-episode plan errors), the median plan Chamfer and gripper error of successes and of the
    failures the world model explains. Rows whose oracle row was not evaluated are left out."""
    out = {}
    for row, described in world_models.items():
        ceiling = f"{described.get('policy', '')} (oracle keyframes)"
        if row not in policies or ceiling not in policies:
            continue
        per_task = {t: _task_failures(policies[row]["tasks"][t]["per_episode"],
                                      policies[ceiling]["tasks"][t]["per_episode"],
                                      (attribution or {}).get(row, {}).get(t)) for t in tasks}
        totals = {k: sum(v[k] for v in per_task.values())
                  for k in ("episodes", "failures", "world_model", "inverse_dynamics", "rescued")}
        errors = {k: _median([x for v in per_task.values() for x in v.pop(f"_{k}")])
                  for k in ("chamfer_success", "chamfer_wm_failure", "gripper_success", "gripper_wm_failure")}
        out[row] = {"oracle_row": ceiling, "tasks": per_task, **totals, "median_plan_errors_mm": errors}
    return out


def _task_failures(planned: list[bool], oracle: list[bool], entries: list[dict] | None) -> dict:
    if len(planned) != len(oracle):
        raise ValueError(f"{len(planned)} planned episodes against {len(oracle)} oracle ones: not the same seeds")
    wm = [i for i, (p, o) in enumerate(zip(planned, oracle)) if not p and o]
    out = {"episodes": len(planned), "failures": sum(not p for p in planned), "world_model": len(wm),
           "inverse_dynamics": sum(not p and not o for p, o in zip(planned, oracle)),
           "rescued": sum(p and not o for p, o in zip(planned, oracle))}
    won = [i for i, p in enumerate(planned) if p]
    for metric, key in (("chamfer_mm", "chamfer"), ("gripper_mm", "gripper")):
        values = [None if entries is None else entries[i].get(metric) for i in range(len(planned))]
        out[f"_{key}_success"] = [values[i] for i in won if values[i] is not None]
        out[f"_{key}_wm_failure"] = [values[i] for i in wm if values[i] is not None]
    return out


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def format_failure_attribution(table: dict) -> str:
    """Markdown: per planned row, its failures split into the world model's and the inverse dynamics'."""
    lines = ["| row | episodes | failures | world model's (oracle row succeeded) | inverse dynamics' (oracle row "
             "failed too) | rescued | plan Chamfer mm: successes / WM failures | gripper mm: successes / WM failures |",
             "|---|---|---|---|---|---|---|---|"]
    for row, t in table.items():
        e = t["median_plan_errors_mm"]
        cell = lambda a, b: f"{_fmt(e[a])} / {_fmt(e[b])}"      # noqa: E731
        lines.append(f"| {row} | {t['episodes']} | {t['failures']} | {t['world_model']} | {t['inverse_dynamics']} | "
                     f"{t['rescued']} | {cell('chamfer_success', 'chamfer_wm_failure')} | "
                     f"{cell('gripper_success', 'gripper_wm_failure')} |")
    return "\n".join(lines)


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.1f}"
