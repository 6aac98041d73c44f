"""Keyframe replay: do an expert episode's keyframe actions, executed one per step, solve its task?

    python benchmarks/keyframe_replay.py [--seeds 100] [--tasks close_box water_plants ...] [--jobs 2]
                                         [--max-frames 49] [--json PATH] [--baseline-seeds N]

Per task and seed (seeds 10000.. as benchmarks/generate.py): the expert runs as the PyBullet source
runs it (a failed attempt retried with the next derived seed, as episodes are made), its frames are
selected as an episode's (`--max-frames`, the suite recipe's 49 by default), then the Gymnasium
environment is reset to the attempt's seed and stepped once per keyframe with the action stored at
that keyframe (`control="keyframe"`: the expert's executor). Success: `info["success"]` on any step.
The environment's `step` runs unchanged except that it renders no observation (a subclass returns
none): cameras do not move anything, and rendering them would cost a third of the run.

- waypoints (ours): keyframes are the expert's waypoints and the action at keyframe i is waypoint i+1;
- baseline, in the same run on the same expert episodes (the first `--baseline-seeds` seeds, all by
  default; 0 skips it): RLBench keypoint discovery (gripper changes and arm stops on the evenly
  subsampled frames) with the per-frame command in force at the next frame as the action: what the
  source stored before waypoints replaced it.

Rates come with a 95 % Wilson interval; the target is >= 95 % on every task. JSON (contracts.md):
{"tasks": {task: {"success_rate", "episodes", "ci95", "keyframes_mean", "failed_seeds"}},
 "baseline": {"name": "rlbench_discovery", "tasks": {...}}, "seeds": [first, last], ...}.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

from dataengine.envs.pybullet_env import PyBulletTaskEnv
from dataengine.seeds import derive_seed
from dataengine.sources.pybullet import PyBulletSource, sim
from dataengine.sources.pybullet.keyframes import discover
from dataengine.sources.pybullet.tasks import TASKS

ROOT = Path(__file__).resolve().parents[1]

SEED0 = 10_000
TARGET = 0.95


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate k / n."""
    if n == 0:
        return 0.0, 1.0
    phat = k / n
    centre = (phat + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(phat * (1 - phat) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return float(max(0.0, centre - half)), float(min(1.0, centre + half))


# -- one seed ----------------------------------------------------------------------------------
_SRC: dict[int, PyBulletSource] = {}


def _source(max_frames: int) -> PyBulletSource:
    if max_frames not in _SRC:
        _SRC[max_frames] = PyBulletSource(PyBulletSource.Params(tasks=list(TASKS), max_frames=max_frames), "bench")
    return _SRC[max_frames]


def expert_world(src: PyBulletSource, task: str, seed: int):
    """The expert's successful attempt for `seed` (the source's retry rule) and its attempt seed."""
    for attempt in range(src.params.max_attempts):
        attempt_seed = seed if attempt == 0 else derive_seed(seed, "attempt", attempt)
        world = src._simulate(sim.client(), task, attempt_seed)
        if world.success:
            return world, attempt_seed, attempt
    return None, seed, src.params.max_attempts


def waypoint_actions(src: PyBulletSource, world) -> np.ndarray:
    _, keys, action = src.recorded_frames(world)
    return action[keys]


def discovery_actions(world, max_frames: int) -> np.ndarray:
    """The former episode layout: evenly subsampled frames, per-frame commands, RLBench keyframes."""
    snaps = world.run.snapshots
    pick = np.unique(np.linspace(0, len(snaps) - 1, min(max_frames, len(snaps))).round().astype(int))
    frames = [snaps[i] for i in pick]
    targets = np.stack([f.target for f in frames])
    action = np.concatenate([targets[1:], targets[-1:]], axis=0)   # the command in force at the next frame
    keys = discover(np.array([float(f.gripper_closed) for f in frames]), np.stack([f.velocities[:7] for f in frames]))
    return action[keys]


class _Blind(PyBulletTaskEnv):
    """The environment without observations: reset and step are the real ones."""

    def _observe(self):
        return {}


def replay(task: str, seed: int, actions: np.ndarray) -> bool:
    env = _Blind(task, cameras=("front",), height=16, width=16, points=64, max_steps=len(actions) + 1)
    env.reset(seed=seed)
    for a in actions:
        if env.step(a)[4]["success"]:
            return True
    return False


def one(job) -> dict:
    task, seed, max_frames, baseline = job
    src = _source(max_frames)
    world, attempt_seed, failed = expert_world(src, task, seed)
    if world is None:
        return {"task": task, "seed": seed, "expert": False, "first_attempt": False}
    ours = waypoint_actions(src, world)
    row = {"task": task, "seed": seed, "expert": True, "first_attempt": failed == 0, "keyframes": len(ours),
           "ours": replay(task, attempt_seed, ours)}
    if baseline:
        base = discovery_actions(world, max_frames)
        row.update(base=replay(task, attempt_seed, base), base_keyframes=len(base))
    return row


# -- all ---------------------------------------------------------------------------------------
def run_all(tasks, seeds: int, jobs: int, max_frames: int, baseline_seeds: int, on_progress) -> list[dict]:
    """Seed-major order (every task's seed 0, then seed 1, ...): a stopped run has all tasks at fewer seeds."""
    work = [(t, SEED0 + s, max_frames, s < baseline_seeds) for s in range(seeds) for t in tasks]
    rows, t0 = [], time.time()
    ctx = mp.get_context("forkserver")
    with ctx.Pool(jobs) if jobs > 1 else _Serial() as pool:
        for i, row in enumerate(pool.imap(one, work, chunksize=1), 1):
            rows.append(row)
            if i % len(tasks) == 0 or i == len(work):
                rate = i / (time.time() - t0)
                print(f"  {i}/{len(work)} episodes, {rate:.2f}/s, ETA {(len(work) - i) / rate:.0f} s",
                      file=sys.stderr, flush=True)
                on_progress(rows, i == len(work))
    return rows


class _Serial:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def imap(self, fn, work, chunksize=1):
        return map(fn, work)


def summarise(rows: list[dict], tasks, key: str, count_key: str) -> dict:
    out = {}
    for task in tasks:
        mine = sorted((r for r in rows if r["task"] == task and r["expert"] and key in r), key=lambda r: r["seed"])
        k, n = sum(bool(r[key]) for r in mine), len(mine)
        out[task] = {"success_rate": k / n if n else 0.0, "episodes": n, "ci95": list(wilson(k, n)),
                     "keyframes_mean": float(np.mean([r[count_key] for r in mine])) if mine else 0.0,
                     "failed_seeds": [r["seed"] for r in mine if not r[key]],
                     "expert_first_attempt": float(np.mean([r["first_attempt"] for r in rows if r["task"] == task]))}
    return out


def print_table(report: dict) -> None:
    base = report.get("baseline", {}).get("tasks", {})
    print("\n| task | episodes | waypoint keyframes | success (95 % CI) | RLBench discovery keyframes "
          "| success (95 % CI) | expert, 1st attempt |")
    print("|---|---|---|---|---|---|---|")
    for task, r in report["tasks"].items():
        b = base.get(task)
        cell = (f"{b['keyframes_mean']:.1f} | {b['success_rate']:.2f} ({b['ci95'][0]:.2f}-{b['ci95'][1]:.2f}), "
                f"{b['episodes']} ep." if b else "- | -")
        print(f"| {task} | {r['episodes']} | {r['keyframes_mean']:.1f} | {r['success_rate']:.2f} "
              f"({r['ci95'][0]:.2f}-{r['ci95'][1]:.2f}) | {cell} | {r['expert_first_attempt']:.2f} |")
    low = [t for t, r in report["tasks"].items() if r["success_rate"] < TARGET]
    print(f"\ntarget >= {TARGET:.0%} on every task: {'met' if not low else 'NOT met on ' + ', '.join(low)}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS), metavar="TASK")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--max-frames", type=int, default=49)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--baseline-seeds", type=int, help="seeds of the baseline (the first N; default all, 0 none)")
    args = ap.parse_args(argv)
    from world_model.outputs_guard import exit_on_bad_json_output

    exit_on_bad_json_output(args.json)   # before the work: never replaces a dataset's or run's file
    baseline_seeds = args.seeds if args.baseline_seeds is None else min(args.baseline_seeds, args.seeds)
    t0 = time.time()

    def report_of(rows, done: bool) -> dict:
        report = {"tasks": summarise(rows, args.tasks, "ours", "keyframes"),
                  "seeds": [SEED0, SEED0 + args.seeds - 1], "max_frames": args.max_frames,
                  "expert_failures": sorted((r["task"], r["seed"]) for r in rows if not r["expert"]),
                  "wall_seconds": round(time.time() - t0, 1), "complete": done}
        if baseline_seeds:
            report["baseline"] = {"name": "rlbench_discovery", "seeds": [SEED0, SEED0 + baseline_seeds - 1],
                                  "tasks": summarise(rows, args.tasks, "base", "base_keyframes")}
        return report

    def write(rows, done: bool) -> None:
        """The JSON after every round of seeds (complete: false until the last), atomically."""
        if args.json:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            tmp = args.json.with_name(args.json.name + ".part")
            tmp.write_text(json.dumps(report_of(rows, done), indent=2))
            tmp.replace(args.json)

    rows = run_all(args.tasks, args.seeds, args.jobs, args.max_frames, baseline_seeds, write)
    print_table(report_of(rows, True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
