"""Closed-loop evaluation of trained policies (and keyframe replay) in the Gymnasium environments.

For each task and episode an evaluation seed is drawn that no training episode used (checked
against the run folders' recorded seeds); the expert is run for it once (oracle.py) and every
policy, plus the replay of the expert's own keyframe actions, acts in a fresh `reset` of that
scene. The inverse dynamics models get the oracle's future keyframes (ground truth, not the world
model's predictions; their rows say "oracle"), and, given keyframe world models (`planners`,
planner.py), also the world model's predicted keyframes: one more row per pairing of a world model
and an inverse dynamics policy (table_rows), named `4dwm` (an RGB-DN world model + pointnet_id) and
`unipi` (an RGB-only one + image_id) as the paper's Table 4 does. A
planned row's rollout gets the oracle with its states withheld (only the scene seed and the
instruction remain); after the rollout its plan is scored against the oracle's keyframes
(attribution.py).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dataengine.api import InputError

from .attribution import plan_errors
from .oracle import record_expert, withheld
from .recordings import save_rrd, save_video
from .rollout import Planned, rollout
from .table4 import task_entry

EVAL_SEED_BASE = 900_000_000      # evaluation scenes: far from the small seeds tests and recipes use
REPLAY = "keyframe_replay"
ORACLE_NOTE = ("future keyframes are oracle ones: the expert's own recorded keyframe observations for each "
               "evaluation seed (ground truth, not world-model predictions)")


@dataclass
class EvalConfig:
    tasks: list[str]
    episodes: int
    seed: int = 0
    videos: Path | None = None
    rrd: Path | None = None
    progress: bool = True
    replan: bool = False          # planned rows: a new plan from every observation (beyond the paper)
    perturb: str | None = None    # one randomisation factor beyond its training range, in every scene


@dataclass
class Results:
    rows: dict[str, dict] = field(default_factory=dict)    # row name -> {"tasks": {task: entry}}
    seeds: dict[str, list[int]] = field(default_factory=dict)
    # planned row -> task -> per episode, the first plan's errors against the oracle (attribution.py)
    attribution: dict[str, dict[str, list[dict]]] = field(default_factory=dict)
    world_models: dict[str, dict] = field(default_factory=dict)    # planned row -> its planner's description


@dataclass
class Row:
    name: str
    policy: object | None            # None: the keyframe replay
    planner: object | None = None    # None: oracle futures (or none, Image-BC)


def row_name(policy) -> str:
    return f"{policy.name} (oracle keyframes)" if policy.needs_future else policy.name


def planned_row_name(policy, planner, replan: bool = False) -> str:
    """`4dwm` (RGB-DN keyframes + pointnet_id), `unipi` (RGB-only keyframes + image_id); any other
    pairing names its policy and the world model's modalities."""
    base = policy.name.split("/")[0]
    if base == "pointnet_id" and planner.has_depth:
        name = "4dwm" if policy.name == "pointnet_id" else f"4dwm ({policy.name})"
    elif base == "image_id" and not planner.has_depth:
        name = "unipi" if policy.name == "image_id" else f"unipi ({policy.name})"
    else:
        name = f"{policy.name} ({'+'.join(planner.modalities)} world-model keyframes)"
    return name + (" /replan" if replan else "")


def table_rows(policies: list, planners: list, replan: bool = False) -> list[Row]:
    """The replay, every policy with oracle futures, then the paper's pairings: an RGB-DN world
    model drives every point-cloud inverse dynamics policy (pointnet_id ...), an RGB-only one every
    image one (image_id ...)."""
    rows = [Row(REPLAY, None)] + [Row(row_name(p), p) for p in policies]
    for planner in planners:
        pairs = [p for p in policies if p.needs_future and p.name.startswith("pointnet_id") == planner.has_depth]
        if not pairs:
            raise InputError(f"--world-model {planner.run}: no inverse dynamics policy to act on its keyframes "
                             f"(it predicts {', '.join(planner.modalities)}; an RGB-DN world model drives "
                             "pointnet_id, which needs depth; an RGB-only one drives image_id)")
        rows += [Row(planned_row_name(p, planner, replan), p, planner) for p in pairs]
    names = [r.name for r in rows]
    for r in rows:          # several world models of one kind: each row also names its run folder
        if r.planner is not None and names.count(r.name) > 1:
            r.name = f"{r.name} [{r.planner.run.name}]"
    return rows


def evaluate(policies: list, cfg: EvalConfig, planners: list | None = None) -> Results:
    """`policies`: LoadedPolicy or PerTaskPolicy (per_task.py) each; one table row per policy, and
    one per (inverse dynamics policy, world model) pairing of `planners` (table_rows)."""
    import gymnasium as gym

    from dataengine.api import ENV_IDS  # noqa: F401  (importing it registers the environments' ids)

    view = _common_view(policies)
    rows = table_rows(policies, planners or [], cfg.replan)
    _check_rows(policies, cfg.tasks, [r.name for r in rows])
    used = set().union(*[set(p.config.get("train_seeds", [])) for p in policies])
    res = Results(rows={r.name: {"tasks": {}} for r in rows})
    # each planned row's world model and the policy acting on it (attribution.failure_attribution)
    res.world_models = {r.name: {**r.planner.describe(), "policy": r.policy.name} for r in rows if r.planner is not None}
    total, done, start = len(cfg.tasks) * cfg.episodes, 0, time.perf_counter()
    for task in cfg.tasks:
        env = gym.make(f"dataengine/{task}-v0", cameras=tuple(view["cameras"]), height=view["height"],
                       width=view["width"], control="keyframe", max_steps=1000, perturb=cfg.perturb)
        wins: dict[str, list[bool]] = {r.name: [] for r in rows}
        seconds: dict[str, float] = {r.name: 0.0 for r in rows}
        res.seeds[task] = []
        for e, oracle in enumerate(_oracles(task, cfg, view, used)):
            res.seeds[task].append(oracle.attempt_seed)
            for row in rows:
                t0 = time.perf_counter()
                r = _episode(env, oracle, row, task, e, cfg)
                seconds[row.name] += time.perf_counter() - t0
                wins[row.name].append(r.success)
                if row.planner is not None:
                    res.attribution.setdefault(row.name, {}).setdefault(task, []).append(_attribution(oracle, row, r))
                _save(cfg, row.name, task, e, r)
            done += 1
            if cfg.progress:
                _progress(done, total, start, task, wins)
        env.close()
        for name in res.rows:
            res.rows[name]["tasks"][task] = task_entry(wins[name], seconds[name])
    if cfg.progress:
        print(file=sys.stderr)
    return res


def _attribution(oracle, row: Row, r) -> dict:
    """A planned episode's entry: its outcome and its first plan's errors (attribution.py)."""
    return {"seed": oracle.attempt_seed, "success": r.success, "actions": r.actions,
            **plan_errors(r.plans[0], oracle.states, row.planner.frames)}


def _episode(env, oracle, row: Row, task: str, e: int, cfg: EvalConfig):
    """One row's rollout of one scene; a planned row's sees the oracle without its states."""
    policy = row.policy.for_task(task) if row.policy is not None else None
    rng = np.random.default_rng([cfg.seed, e])
    keep = cfg.videos is not None or cfg.rrd is not None
    if row.planner is None:
        return rollout(env, oracle, policy, rng, keep_frames=keep)
    futures = Planned(row.planner, seed=(cfg.seed * 100_000 + e) * 1_000, replan=cfg.replan)
    return rollout(env, withheld(oracle), policy, rng, keep_frames=keep, futures=futures)


def _check_rows(policies: list, tasks: list[str], names: list[str]) -> None:
    """Before any episode: one row per policy (two runs of the same name would share one), and a
    model for every task (a per-task run may lack one)."""
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InputError(f"the runs give the same table row {twice} (the same model and options twice); "
                         "evaluate them separately")
    for p in policies:
        for task in tasks:
            p.for_task(task)


def _common_view(policies: list) -> dict:
    """The cameras and image size every policy was trained on (one oracle recording serves all)."""
    views = {(tuple(p.config["cameras"]), p.config["height"], p.config["width"]) for p in policies}
    if len(views) > 1:
        raise InputError(f"the runs were trained on different cameras or image sizes ({sorted(views)}); "
                         "evaluate them separately")
    cams, h, w = views.pop() if views else (("front",), 64, 64)
    return {"cameras": list(cams), "height": int(h), "width": int(w)}


def _oracles(task: str, cfg: EvalConfig, view: dict, used: set[int]):
    """The expert for `cfg.episodes` evaluation seeds of `task`, skipping any a training episode used."""
    seed, made = EVAL_SEED_BASE + 10_000 * cfg.seed, 0
    while made < cfg.episodes:
        seed += 1
        if seed in used:
            continue
        oracle = record_expert(task, seed, view["cameras"], view["height"], view["width"], cfg.perturb)
        if oracle.attempt_seed in used:
            continue
        made += 1
        yield oracle


def _save(cfg: EvalConfig, name: str, task: str, e: int, r) -> None:
    slug = "".join(c if c.isalnum() or c == "_" else "-" for c in name.replace(" (oracle keyframes)", ""))
    stem = f"{'-'.join(filter(None, slug.split('-')))}_{task}_{e:03d}"
    if cfg.videos is not None:
        frames = _beside_plan(r.frames, r.plans[0]) if r.plans else r.frames
        save_video(cfg.videos / f"{stem}.mp4", frames, fps=2.0)      # one frame per keyframe
    if cfg.rrd is not None:
        save_rrd(cfg.rrd / f"{stem}.rrd", r.frames, f"{name} {task} episode {e}", r.success)


def _progress(done: int, total: int, start: float, task: str, wins: dict) -> None:
    rate = done / max(time.perf_counter() - start, 1e-9)
    now = "  ".join(f"{k.split(' ')[0]} {sum(v)}/{len(v)}" for k, v in wins.items())
    print(f"\r[{done}/{total}] {rate * 60:.1f} episodes/min  ETA {(total - done) / max(rate, 1e-9):.0f} s  "
          f"{task}: {now}", end="", file=sys.stderr, flush=True)


def _beside_plan(executed: list[np.ndarray], plan: list) -> list[np.ndarray]:
    """Each executed frame (after reset, after each action) beside the keyframe the first plan
    predicted for that moment (the first camera; after reset: the observation itself)."""
    predicted = [executed[0]] + [next(iter(s.views.values())).rgb for s in plan]
    return [np.concatenate([f, predicted[min(i, len(predicted) - 1)]], axis=1) for i, f in enumerate(executed)]
