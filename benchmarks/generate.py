"""Synthetic PyBullet suite: expert success per task, episodes/hour, frames/s, pipeline overhead.

    python benchmarks/generate.py [--seeds 100] [--episodes 12] [--size 128] [--json PATH]

- success: each task's scripted expert over `--seeds` seeds (simulation only, first attempt, no
  retries), the target being at least 95 % per task;
- throughput: `PyBulletSource.episode()` (simulate, render RGB/depth/segmentation, geometric normals,
  keyframes, Episode assembly) for `--episodes` episodes of the suite, beside the bare cost of the
  same simulation plus `getCameraImage` for the same cameras and frames in the same run;
- scaling: the same episodes on 2 worker processes against 1.
Timings are printed, never asserted by tests.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time

import numpy as np
import pybullet as p

from dataengine.sources.pybullet import PyBulletSource, sim
from dataengine.sources.pybullet.controller import restore
from dataengine.sources.pybullet.tasks import DEFAULT_TASKS, TASKS

CAMERAS = ["front", "overhead", "wrist"]


def success_rates(seeds: int) -> dict:
    src = PyBulletSource(PyBulletSource.Params(tasks=list(TASKS)), "bench")
    out = {}
    for name in TASKS:
        t0 = time.perf_counter()
        ok = sum(src._simulate(sim.client(), name, 10_000 + s)["success"] for s in range(seeds))
        out[name] = {"success_rate": ok / seeds, "seeds": seeds, "default": name in DEFAULT_TASKS,
                     "sim_seconds_per_episode": (time.perf_counter() - t0) / seeds}
    return out


def _params(size):
    return PyBulletSource.Params(cameras=CAMERAS, height=size, width=size)


def bare(size, episodes) -> tuple[float, int]:
    """Seconds and frames for: the expert's simulation + getCameraImage per camera and frame."""
    src = PyBulletSource(_params(size), "bench")
    cid, frames, t0 = sim.client(), 0, time.perf_counter()
    for i in range(episodes):
        w = src._simulate(cid, src.task_name(i), i)
        snaps = w["run"].snapshots
        idx = np.unique(np.linspace(0, len(snaps) - 1, min(src.params.max_frames, len(snaps))).round())
        for k in idx.astype(int):
            restore(cid, snaps[k].bodies)
            for spec in w["cameras"]:
                from dataengine.sources.pybullet import cameras
                T = spec.T_static if spec.T_static is not None else cameras.wrist_pose(*snaps[k].hand)
                p.getCameraImage(size, size, cameras.view_matrix(T), spec.proj,
                                 renderer=p.ER_TINY_RENDERER, physicsClientId=cid)
            frames += 1
    return time.perf_counter() - t0, frames


def _episode(args):
    size, i = args
    ep = PyBulletSource(_params(size), "bench").episode(i, i)
    return ep.num_frames


def pipeline(size, episodes, workers) -> tuple[float, int]:
    t0 = time.perf_counter()
    jobs = [(size, i) for i in range(episodes)]
    if workers == 1:
        frames = sum(map(_episode, jobs))
    else:
        with mp.get_context("spawn").Pool(workers) as pool:
            frames = sum(pool.map(_episode, jobs, chunksize=1))
    return time.perf_counter() - t0, frames


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--episodes", type=int, default=len(DEFAULT_TASKS))
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--json", dest="json_path")
    ap.add_argument("--skip-success", action="store_true")
    a = ap.parse_args(argv)
    report: dict = {"cameras": CAMERAS, "resolution": a.size}
    if not a.skip_success:
        report["tasks"] = success_rates(a.seeds)
        print(f"{'task':20s} {'success':>8s} {'s/episode':>10s}")
        for name, r in report["tasks"].items():
            flag = "" if r["default"] else "  (experimental)"
            print(f"{name:20s} {r['success_rate']:8.2f} {r['sim_seconds_per_episode']:10.2f}{flag}")
    tb, fb = bare(a.size, a.episodes)
    t1, f1 = pipeline(a.size, a.episodes, 1)
    t2, f2 = pipeline(a.size, a.episodes, 2)
    report["throughput"] = {
        "episodes": a.episodes,
        "bare": {"seconds": tb, "frames_per_s": fb / tb, "episodes_per_hour": 3600 * a.episodes / tb},
        "pipeline_1_worker": {"seconds": t1, "frames_per_s": f1 / t1,
                              "episodes_per_hour": 3600 * a.episodes / t1},
        "pipeline_2_workers": {"seconds": t2, "frames_per_s": f2 / t2,
                               "episodes_per_hour": 3600 * a.episodes / t2},
        "overhead_vs_bare": t1 / tb - 1, "speedup_2_workers": t1 / t2,
    }
    th = report["throughput"]
    for k in ("bare", "pipeline_1_worker", "pipeline_2_workers"):
        print(f"{k:20s} {th[k]['episodes_per_hour']:9.0f} episodes/h {th[k]['frames_per_s']:7.2f} frames/s")
    print(f"overhead vs bare {100 * th['overhead_vs_bare']:.0f} %  (target <= 15 %); "
          f"2 workers {th['speedup_2_workers']:.2f}x (target >= 1.8x)")
    if a.json_path:
        with open(a.json_path, "w") as f:
            json.dump(report, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
