"""Synthetic PyBullet suite: expert success per task, episodes/hour, frames/s, pipeline overhead.

    python benchmarks/generate.py [--seeds 100] [--episodes 32] [--recipe recipes/pybullet_suite.yaml]
                                  [--jobs 2] [--json PATH] [--skip-success] [--skip-throughput]

- success: each task's scripted expert over `--seeds` seeds (simulation only, first attempt, no
  retries, no rendering), the target being at least 95 % per task; seeds run on `--jobs` processes.
- throughput, all on the same episodes (the recipe's first `--episodes` (index, seed) units) in the
  same run:
  * bare: the expert's simulation (with the source's retries) + one `getCameraImage` per camera and
    recorded frame, with exactly the source's arguments, and nothing else (no conversion);
  * source: `PyBulletSource.episode()` in this process (render + depth, normals, segmentation,
    episode assembly): the overhead the source itself adds;
  * build: `dataengine.build.build` on the recipe with an episodes override, workers 1 and 2, into
    temporary folders: everything (worker start-up, encoding, shards, manifest) included.
  Wall-clock seconds are the headline; CPU seconds are printed beside them for bare and source,
  because on a shared machine CPU time is the steadier measure of relative cost.
Timings are printed, never asserted by tests.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from dataengine.build import build, episode_counts
from dataengine.memory import retain_freed_memory
from dataengine.plan import plan_units
from dataengine.recipe import parse_recipe
from dataengine.seeds import derive_seed
from dataengine.sources.pybullet import PyBulletSource, cameras, sim
from dataengine.sources.pybullet.controller import restore
from dataengine.sources.pybullet.tasks import DEFAULT_TASKS, TASKS

ROOT = Path(__file__).resolve().parents[1]

SUITE = ROOT / "recipes" / "pybullet_suite.yaml"
SEED0 = 10_000


# -- success -----------------------------------------------------------------------------------
def _success_one(job) -> tuple[str, int, bool, float]:
    name, seed = job
    src = _success_source()
    t0 = time.process_time()
    ok = bool(src._simulate(sim.client(), name, seed).success)
    return name, seed, ok, time.process_time() - t0


_SRC = None


def _success_source():
    global _SRC
    if _SRC is None:
        _SRC = PyBulletSource(PyBulletSource.Params(tasks=list(TASKS)), "bench")
    return _SRC


def success_rates(seeds: int, jobs: int, tasks=None) -> dict:
    tasks = list(tasks or TASKS)
    work = [(name, SEED0 + s) for name in tasks for s in range(seeds)]
    if jobs > 1:
        with mp.get_context("forkserver").Pool(jobs) as pool:
            rows = pool.map(_success_one, work, chunksize=4)
    else:
        rows = list(map(_success_one, work))
    out = {}
    for name in tasks:
        mine = [r for r in rows if r[0] == name]
        failed = [r[1] for r in mine if not r[2]]
        out[name] = {"success_rate": 1 - len(failed) / seeds, "seeds": seeds,
                     "first_seed": SEED0, "failed_seeds": failed[:20],
                     "default": name in DEFAULT_TASKS,
                     "sim_cpu_seconds_per_episode": float(np.mean([r[3] for r in mine]))}
    return out


# -- throughput ---------------------------------------------------------------------------------
def suite_recipe(path: Path, episodes: int, workers: int):
    data = yaml.safe_load(Path(path).read_text())
    data["sources"] = [{**data["sources"][0], "episodes": episodes}]
    data["executor"] = {"type": "local", "workers": workers}
    data["on_error"] = "stop"
    return parse_recipe(data, str(path))


def units(recipe) -> list:
    return plan_units(recipe, episode_counts(recipe))


def bare(src: PyBulletSource, jobs) -> dict:
    """The expert's simulation (with the source's retry rule) + getCameraImage per camera and frame."""
    p = src.params
    cid, frames, renders = sim.client(), 0, 0
    w0, c0 = time.perf_counter(), time.process_time()
    for u in jobs:
        name = src.task_name(u.index)
        for attempt in range(p.max_attempts):
            seed = u.seed if attempt == 0 else derive_seed(u.seed, "attempt", attempt)
            world = src._simulate(cid, name, seed)
            if world.success:
                break
        picked, _, _ = src.recorded_frames(world)     # the frames the source keeps (keyframes included)
        light = (world.look.light_direction, world.look.light_colour)
        for f in picked:
            restore(cid, f.bodies)
            for spec in world.cameras:
                T = spec.T_static if spec.T_static is not None else cameras.wrist_pose(*f.hand)
                cameras.capture(cid, T, spec.proj, p.width, p.height, light, p.shadows)
                renders += 1
            frames += 1
    return _row(time.perf_counter() - w0, time.process_time() - c0, len(jobs), frames, renders)


def source(src: PyBulletSource, jobs) -> dict:
    frames = renders = 0
    w0, c0 = time.perf_counter(), time.process_time()
    for u in jobs:
        ep = src.episode(u.index, u.seed)
        frames += ep.num_frames
        renders += ep.num_frames * len(ep.cameras)
    return _row(time.perf_counter() - w0, time.process_time() - c0, len(jobs), frames, renders)


def built(recipe_path: Path, episodes: int, workers: int) -> dict:
    recipe = suite_recipe(recipe_path, episodes, workers)
    with tempfile.TemporaryDirectory(prefix="bench_generate_") as tmp:
        w0 = time.perf_counter()
        summary = build(recipe, Path(tmp) / "out", progress=False)
        wall = time.perf_counter() - w0
    row = _row(wall, None, summary.episodes, None, summary.samples)
    row.update(samples=summary.samples, bytes=summary.bytes, workers=workers)
    return row


def _row(wall, cpu, episodes, frames, renders) -> dict:
    row = {"seconds": wall, "cpu_seconds": cpu, "episodes": episodes,
           "episodes_per_hour": 3600 * episodes / wall}
    if frames is not None:
        row.update(frames=frames, frames_per_s=frames / wall, camera_frames=renders,
                   camera_frames_per_s=renders / wall)
    return row


def throughput(recipe_path: Path, episodes: int) -> dict:
    retain_freed_memory()   # as build workers do (dataengine/memory.py): bare is measured at its best
    recipe = suite_recipe(recipe_path, episodes, 1)
    params = PyBulletSource.Params(**recipe.sources[0].params)
    jobs = units(recipe)
    src = PyBulletSource(params, recipe.sources[0].name)
    src.episode(jobs[0].index, jobs[0].seed)       # warm up (imports, URDF and texture cache)
    out = {"recipe": str(recipe_path), "episodes": episodes, "cameras": params.cameras,
           "resolution": [params.height, params.width], "max_frames": params.max_frames}
    out["bare"] = bare(src, jobs)
    out["source"] = source(src, jobs)
    frames, renders = out["bare"]["frames"], out["bare"]["camera_frames"]
    for workers in (1, 2):
        row = built(recipe_path, episodes, workers)
        row.update(frames=frames, frames_per_s=frames / row["seconds"], camera_frames=renders,
                   camera_frames_per_s=renders / row["seconds"])
        out[f"build_{workers}_worker{'s' if workers > 1 else ''}"] = row
    b, s = out["bare"], out["source"]
    out["source_overhead_vs_bare"] = s["seconds"] / b["seconds"] - 1
    out["source_overhead_vs_bare_cpu"] = s["cpu_seconds"] / b["cpu_seconds"] - 1
    out["overhead_vs_bare"] = out["build_1_worker"]["seconds"] / b["seconds"] - 1
    out["speedup_2_workers"] = out["build_1_worker"]["seconds"] / out["build_2_workers"]["seconds"]
    return out


def print_tables(report: dict) -> None:
    if "tasks" in report:
        print(f"\n{'task':20s} {'success':>8s} {'seeds':>6s} {'sim CPU s/ep':>13s}")
        for name, r in report["tasks"].items():
            flag = "" if r["default"] else "  (experimental)"
            print(f"{name:20s} {r['success_rate']:8.2f} {r['seeds']:6d} "
                  f"{r['sim_cpu_seconds_per_episode']:13.2f}{flag}")
    th = report.get("throughput")
    if th:
        print(f"\n{th['episodes']} episodes, cameras {', '.join(th['cameras'])}, "
              f"{th['resolution'][0]}x{th['resolution'][1]}, <= {th['max_frames']} frames")
        print(f"{'run':18s} {'wall s':>8s} {'CPU s':>8s} {'episodes/h':>11s} {'frames/s':>9s} "
              f"{'cam-frames/s':>13s}")
        for k in ("bare", "source", "build_1_worker", "build_2_workers"):
            r = th[k]
            cpu = f"{r['cpu_seconds']:8.1f}" if r.get("cpu_seconds") is not None else f"{'-':>8s}"
            print(f"{k:18s} {r['seconds']:8.1f} {cpu} {r['episodes_per_hour']:11.0f} "
                  f"{r['frames_per_s']:9.2f} {r['camera_frames_per_s']:13.1f}")
        print(f"source overhead vs bare: {100 * th['source_overhead_vs_bare']:.0f} % wall, "
              f"{100 * th['source_overhead_vs_bare_cpu']:.0f} % CPU")
        print(f"build (1 worker) overhead vs bare: {100 * th['overhead_vs_bare']:.0f} % "
              f"(target <= 15 %); 2 workers {th['speedup_2_workers']:.2f}x (target >= 1.8x)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--tasks", nargs="*", help="success for these tasks only (default: all)")
    ap.add_argument("--jobs", type=int, default=2, help="processes for the success rates")
    ap.add_argument("--episodes", type=int, default=32,
                    help="fewer make the 2-worker row granularity-bound (the suite recipe has 120; "
                         "16 give 9 tasks of uneven cost, 8 give 5)")
    ap.add_argument("--recipe", type=Path, default=SUITE)
    ap.add_argument("--json", dest="json_path")
    ap.add_argument("--skip-success", action="store_true")
    ap.add_argument("--skip-throughput", action="store_true")
    a = ap.parse_args(argv)
    from world_model.outputs_guard import exit_on_bad_json_output

    exit_on_bad_json_output(a.json_path)   # before the work: never replaces a dataset's or run's file
    report: dict = {}
    if not a.skip_success:
        report["tasks"] = success_rates(a.seeds, a.jobs, a.tasks)
    if not a.skip_throughput:
        report["throughput"] = throughput(a.recipe, a.episodes)
    print_tables(report)
    if a.json_path:
        Path(a.json_path).write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
