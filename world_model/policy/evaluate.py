"""Closed-loop evaluation of trained policies (and keyframe replay) in the Gymnasium environments.

For each task and episode an evaluation seed is drawn that no training episode used (checked
against the run folders' recorded seeds); the expert is run for it once (oracle.py) and every
policy, plus the replay of the expert's own keyframe actions, acts in a fresh `reset` of that
scene. The inverse dynamics models get the oracle's future keyframes (ground truth, not the world
model's predictions): the output says so.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dataengine.errors import InputError

from .oracle import record_expert
from .recordings import save_rrd, save_video
from .rollout import rollout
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


@dataclass
class Results:
    rows: dict[str, dict] = field(default_factory=dict)    # row name -> {"tasks": {task: entry}}
    seeds: dict[str, list[int]] = field(default_factory=dict)


def row_name(policy) -> str:
    return f"{policy.name} (oracle keyframes)" if policy.needs_future else policy.name


def evaluate(policies: list, cfg: EvalConfig) -> Results:
    """`policies`: LoadedPolicy or PerTaskPolicy (per_task.py) each; one table row per policy."""
    import gymnasium as gym

    import dataengine.envs  # noqa: F401  (registers the ids)

    view = _common_view(policies)
    _check_rows(policies, cfg.tasks)
    used = set().union(*[set(p.config.get("train_seeds", [])) for p in policies])
    res = Results(rows={REPLAY: {"tasks": {}}, **{row_name(p): {"tasks": {}} for p in policies}})
    total, done, start = len(cfg.tasks) * cfg.episodes, 0, time.perf_counter()
    for task in cfg.tasks:
        env = gym.make(f"dataengine/{task}-v0", cameras=tuple(view["cameras"]), height=view["height"],
                       width=view["width"], control="keyframe", max_steps=1000)
        wins: dict[str, list[bool]] = {name: [] for name in res.rows}
        res.seeds[task] = []
        for e, oracle in enumerate(_oracles(task, cfg, view, used)):
            res.seeds[task].append(oracle.attempt_seed)
            for name, policy in [(REPLAY, None)] + [(row_name(p), p.for_task(task)) for p in policies]:
                rng = np.random.default_rng([cfg.seed, e])
                keep = cfg.videos is not None or cfg.rrd is not None
                r = rollout(env, oracle, policy, rng, keep_frames=keep)
                wins[name].append(r.success)
                _save(cfg, name, task, e, r)
            done += 1
            if cfg.progress:
                _progress(done, total, start, task, wins)
        env.close()
        for name in res.rows:
            res.rows[name]["tasks"][task] = task_entry(wins[name])
    if cfg.progress:
        print(file=sys.stderr)
    return res


def _check_rows(policies: list, tasks: list[str]) -> None:
    """Before any episode: one row per policy (two runs of the same name would share one), and a
    model for every task (a per-task run may lack one)."""
    names = [row_name(p) for p in policies]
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
        oracle = record_expert(task, seed, view["cameras"], view["height"], view["width"])
        if oracle.attempt_seed in used:
            continue
        made += 1
        yield oracle


def _save(cfg: EvalConfig, name: str, task: str, e: int, r) -> None:
    stem = f"{name.split(' ')[0].replace('/', '-')}_{task}_{e:03d}"
    if cfg.videos is not None:
        save_video(cfg.videos / f"{stem}.mp4", r.frames, fps=2.0)      # one frame per keyframe
    if cfg.rrd is not None:
        save_rrd(cfg.rrd / f"{stem}.rrd", r.frames, f"{name} {task} episode {e}", r.success)


def _progress(done: int, total: int, start: float, task: str, wins: dict) -> None:
    rate = done / max(time.perf_counter() - start, 1e-9)
    now = "  ".join(f"{k.split(' ')[0]} {sum(v)}/{len(v)}" for k, v in wins.items())
    print(f"\r[{done}/{total}] {rate * 60:.1f} episodes/min  ETA {(total - done) / max(rate, 1e-9):.0f} s  "
          f"{task}: {now}", end="", file=sys.stderr, flush=True)
