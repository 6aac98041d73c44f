"""Normal integration on the nine DiLiGenT objects (and a full 480x640 frame): MADE (mm) and seconds.

    python benchmarks/normal_integration.py [--json PATH] [--k 2] [--no-baseline] [--no-full-frame]
                                            (full frames: procedural and PyBullet, 480x640)
                                            [--sequence 3]        # + 480x640 frames, warm vs cold
                                            [--device cpu|cuda]   # ours on the torch backend
                                            [--jobs 2]            # + the nine on 2 processes
                                            [--tolerance-spread]  # + inner tolerance x0.8-1.25

"objects" holds ours (multigrid-preconditioned BiNI); "baseline" the same energy solved the plain way
(Jacobi-preconditioned CG, rtol 1e-3: the reference implementation's solver) in this process;
"reference" the README figures of the reference implementation.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # BLAS threads thrash on a shared 2-core machine
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import multiprocessing as mp  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from world_model.common.metrics import made  # noqa: E402
from world_model.reconstruct.bini import REFERENCE_SOLVER, bini  # noqa: E402
from world_model.reconstruct.diligent import OBJECTS, load_object  # noqa: E402
from world_model.reconstruct.synthetic import procedural_clip  # noqa: E402

REFERENCE = {"bear": 0.334, "buddha": 1.098, "cat": 0.074, "cow": 0.058, "goblet": 9.018,
             "harvest": 1.838, "pot1": 0.635, "pot2": 0.220, "reading": 0.257}
REFERENCE_SECONDS = {"all_nine": 25.5, "full_frame_480x640": 167.0}
BASELINE = REFERENCE_SOLVER
MOVING_ID = 2       # the procedural source's effector sphere, the part that moves between frames


def _one_object(job) -> tuple[str, dict]:
    name, k, solver = job
    ob = load_object(name)
    t0 = time.perf_counter()
    res = bini(ob.normal, ob.mask, ob.K, k=k, **solver)
    return name, {"made_mm": made(res.depth, ob.depth_gt, ob.mask),
                  "seconds": time.perf_counter() - t0, "iterations": res.iterations}


def run_objects(k: float, **solver) -> dict:
    return dict(_one_object((name, k, solver)) for name in OBJECTS)


def run_objects_parallel(k: float, jobs: int, **solver) -> dict:
    """All nine on `jobs` processes, largest first (the objects are independent problems): wall
    seconds from before the pool starts (interpreter start-up and imports included) to the last
    result, and the errors, which must equal the serial run's."""
    order = sorted(OBJECTS, key=lambda n: -int(load_object(n).mask.sum()))
    t0 = time.perf_counter()
    with ProcessPoolExecutor(jobs, mp_context=mp.get_context("forkserver")) as pool:
        rows = dict(pool.map(_one_object, [(n, k, solver) for n in order]))
    return {"jobs": jobs, "wall_seconds": time.perf_counter() - t0,
            "objects": {n: rows[n] for n in OBJECTS}}


def run_full_frame(k: float, **solver) -> dict:
    """A 480x640 procedural frame, every pixel integrated (no mask): the table, the spheres, and the
    background beyond the table given a fronto-parallel normal (its depth is unknown, not scored)."""
    clip = procedural_clip(frames=2, height=480, width=640, seed=0, camera="front")
    normal, depth = clip.normal[0].copy(), clip.depth[0]
    normal[depth <= 0] = (0.0, 0.0, -1.0)
    t0 = time.perf_counter()
    res = bini(normal, np.ones(depth.shape, bool), clip.K, k=k, **solver)
    sec = time.perf_counter() - t0
    ok = depth > 0
    table = clip.segmentation[0] == 1
    return {"seconds": sec, "iterations": res.iterations,
            "made_table_mm": 1000 * made(res.depth, depth, table), "pixels": int(depth.size),
            "valid_pixels": int(ok.sum())}


def run_robot_frame(k: float, **solver) -> dict:
    """A 480x640 PyBullet frame (pick_and_place, front camera): every pixel is real geometry (table,
    floor, walls, the Panda, objects), integrated with no mask. Normal integration fixes each part
    separated by depth discontinuities only up to its own scale, so parts are scored one by one
    (MADE after each part's own median scale, relative to its depth) and the table in mm."""
    from dataengine.sources import make_source

    params = {"tasks": ["pick_and_place"], "cameras": ["front"], "height": 480, "width": 640,
              "max_frames": 2}
    cam = make_source("pybullet", "robot_frame", params).episode(0, 0).cameras[0]
    depth, seg = cam.depth[0].astype(np.float64), cam.segmentation[0]
    t0 = time.perf_counter()
    res = bini(cam.normal[0].astype(np.float64), np.ones(depth.shape, bool), cam.K, k=k, **solver)
    sec = time.perf_counter() - t0
    parts = {}
    for sid, name in sorted(cam.segmentation_labels.items()):
        m = seg == sid
        if m.sum() >= 1000:     # parts big enough to score
            parts[name] = {"pixels": int(m.sum()),
                           "relative_error": made(res.depth, depth, m) / float(np.mean(depth[m]))}
    return {"seconds": sec, "iterations": res.iterations, "cg_iterations": res.cg_iterations,
            "pixels": int(depth.size), "parts": parts,
            "made_table_mm": 1000 * made(res.depth, depth, seg == _label_id(cam, "table"))}


def _label_id(cam, name: str) -> int:
    return next(i for i, n in cam.segmentation_labels.items() if n == name)


def _full_frame_input(clip, t: int):
    normal, depth = clip.normal[t].copy(), clip.depth[t]
    normal[depth <= 0] = (0.0, 0.0, -1.0)
    seg = clip.segmentation[t]
    return normal, depth, seg > 0, seg == MOVING_ID    # scored: table and objects; the moving one


def run_full_frame_sequence(k: float, frames: int = 3, **solver) -> dict:
    """Consecutive 480x640 frames of one procedural clip (a sphere moves over the table), every
    pixel integrated. Each frame t >= 1 is solved twice in the same run: cold (from zero, as the
    single-frame figure) and warm (IRLS started from frame t-1's warm result: what a video gives
    for free). Errors on the table and objects (MADE, median-scale fit) must stay the same."""
    clip = procedural_clip(frames=frames, height=480, width=640, seed=0, camera="front")
    mask, rows, prev = np.ones(clip.depth.shape[1:], bool), [], None
    for t in range(frames):
        normal, depth, scored, moving = _full_frame_input(clip, t)
        row = {"frame": t}
        start = prev                       # frame t-1's result (its warm one from frame 2 on)
        for mode in ("cold", "warm") if t else ("cold",):
            warm = {} if mode == "cold" else {"z0": start.log_depth}
            t0 = time.perf_counter()
            res = bini(normal, mask, clip.K, k=k, **warm, **solver)
            row[mode] = {"seconds": time.perf_counter() - t0, "iterations": res.iterations,
                         "cg_iterations": res.cg_iterations,
                         "made_mm": 1000 * made(res.depth, depth, scored),
                         "made_moving_mm": 1000 * made(res.depth, depth, moving)}
            prev = res
        rows.append(row)
    warm = [r["warm"] for r in rows[1:]]
    cold = [r["cold"] for r in rows[1:]]
    mean = lambda rs, key: float(np.mean([r[key] for r in rs]))  # noqa: E731
    return {"frames": rows, "pixels": int(mask.size), "moving_pixels": int(moving.sum()),
            "max_flow_px": float(np.abs(clip.flow[:-1]).max()),
            "warm_seconds_per_frame": mean(warm, "seconds"), "cold_seconds_per_frame": mean(cold, "seconds"),
            "warm_made_mm": mean(warm, "made_mm"), "cold_made_mm": mean(cold, "made_mm")}


SPREAD_FACTORS = (0.8, 0.9, 1.0, 1.1, 1.25)


def run_tolerance_spread(k: float) -> dict:
    """How much each object's error depends on solver detail: ours and the reference behaviour, each
    with its inner CG tolerance scaled by 0.8-1.25 (the same energy, stopping rule and data). A
    solver whose figures swing under that is reporting where its inexact solves stopped."""
    out = {}
    for label, solver in (("ours", {"cg_rtol": 1e-4}), ("reference_behaviour", dict(BASELINE))):
        runs = [run_objects(k, **{**solver, "cg_rtol": f * solver["cg_rtol"]}) for f in SPREAD_FACTORS]
        out[label] = {n: {"min_mm": min(r[n]["made_mm"] for r in runs),
                          "max_mm": max(r[n]["made_mm"] for r in runs)} for n in OBJECTS}
    return {"factors": list(SPREAD_FACTORS), **out}


def spread_table(spread: dict) -> str:
    lines = [f"{'object':10s} {'ours min-max mm':>18s} {'ref-behaviour min-max mm':>26s} {'ref mm':>7s}"]
    for n in OBJECTS:
        o, r = spread["ours"][n], spread["reference_behaviour"][n]
        lines.append(f"{n:10s} {o['min_mm']:8.3f}-{o['max_mm']:.3f} {r['min_mm']:16.3f}-{r['max_mm']:.3f}"
                     f" {REFERENCE[n]:7.3f}")
    return "\n".join(lines)


def table(rows: dict, base: dict | None) -> str:
    lines = [f"{'object':10s} {'ours mm':>9s} {'ours s':>7s} {'base mm':>9s} {'base s':>7s} {'ref mm':>7s}"]
    for name, r in rows.items():
        b = base[name] if base else {"made_mm": float("nan"), "seconds": float("nan")}
        lines.append(f"{name:10s} {r['made_mm']:9.3f} {r['seconds']:7.2f} {b['made_mm']:9.3f} "
                     f"{b['seconds']:7.2f} {REFERENCE[name]:7.3f}")
    mean = lambda d, key: np.mean([v[key] for v in d.values()])  # noqa: E731
    tot = lambda d: sum(v["seconds"] for v in d.values())  # noqa: E731
    lines.append(f"{'mean/total':10s} {mean(rows, 'made_mm'):9.3f} {tot(rows):7.2f} "
                 f"{mean(base, 'made_mm') if base else float('nan'):9.3f} "
                 f"{tot(base) if base else float('nan'):7.2f} {np.mean(list(REFERENCE.values())):7.3f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--k", type=float, default=2.0)
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--no-full-frame", action="store_true")
    ap.add_argument("--sequence", type=int, default=0, help="frames of the 480x640 sequence pass "
                                                            "(warm vs cold starts; off below 2)")
    ap.add_argument("--device", help="run ours on the torch backend on this device")
    ap.add_argument("--tolerance-spread", action="store_true",
                    help="+ the nine with each solver's inner tolerance scaled by 0.8-1.25")
    ap.add_argument("--jobs", type=int, default=2, help="processes for the parallel pass over the "
                                                        "nine (0 = skip it)")
    args = ap.parse_args(argv)
    from world_model.outputs_guard import exit_on_bad_json_output

    exit_on_bad_json_output(args.json)   # before the work: never replaces a dataset's or run's file
    solver = {"backend": "torch", "device": args.device} if args.device else {}
    ours = run_objects(args.k, **solver)
    base = None if args.no_baseline else run_objects(args.k, **BASELINE)
    print(table(ours, base))
    report = {"objects": ours, "reference": {"objects": {k: {"made_mm": v} for k, v in REFERENCE.items()},
                                              "seconds": REFERENCE_SECONDS}, "k": args.k,
              "backend": solver or {"backend": "numpy"}}
    if base:
        report["baseline"] = {"objects": base, "solver": BASELINE}
    if args.jobs > 0:
        par = report["parallel"] = run_objects_parallel(args.k, args.jobs, **solver)
        same = all(abs(par["objects"][n]["made_mm"] - ours[n]["made_mm"]) < 1e-9 for n in OBJECTS)
        print(f"all nine on {args.jobs} processes: {par['wall_seconds']:.2f} s wall "
              f"(serial {sum(v['seconds'] for v in ours.values()):.2f} s; "
              f"errors {'identical' if same else 'DIFFER'} to the serial run)")
    if not args.no_full_frame:
        report["full_frame"] = run_full_frame(args.k, **solver)
        f = report["full_frame"]
        print(f"full 480x640 frame, no mask: {f['seconds']:.2f} s, {f['iterations']} IRLS iterations, "
              f"table MADE {f['made_table_mm']:.2f} mm (reference implementation: 167 s)")
        r = report["robot_frame"] = run_robot_frame(args.k, **solver)
        print(f"PyBullet 480x640 frame (every pixel real geometry), no mask: {r['seconds']:.2f} s, "
              f"{r['iterations']} IRLS iterations, table MADE {r['made_table_mm']:.2f} mm; error per "
              "part (own scale, relative): " + ", ".join(f"{n} {v['relative_error']:.4f}"
                                                       for n, v in r["parts"].items()))
    if args.sequence > 1:
        seq = report["full_frame_sequence"] = run_full_frame_sequence(args.k, args.sequence, **solver)
        print(f"480x640 sequence, frames 1-{args.sequence - 1}: warm-started from the previous frame "
              f"{seq['warm_seconds_per_frame']:.2f} s/frame (MADE {seq['warm_made_mm']:.2f} mm), "
              f"cold {seq['cold_seconds_per_frame']:.2f} s/frame (MADE {seq['cold_made_mm']:.2f} mm)")
        for r in seq["frames"][1:]:
            w, c = r["warm"], r["cold"]
            print(f"  frame {r['frame']}: warm {w['seconds']:.2f} s, {w['iterations']} IRLS / "
                  f"{w['cg_iterations']} CG; cold {c['seconds']:.2f} s, {c['iterations']} IRLS / "
                  f"{c['cg_iterations']} CG")
    if args.tolerance_spread:
        report["tolerance_spread"] = run_tolerance_spread(args.k)
        print("inner tolerance x" + "/".join(f"{f:g}" for f in SPREAD_FACTORS) + ":")
        print(spread_table(report["tolerance_spread"]))
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
