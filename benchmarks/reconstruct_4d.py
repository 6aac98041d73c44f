"""4D reconstruction ablation on synthetic clips with ground truth (the paper's loss ablation).

    python benchmarks/reconstruct_4d.py [--json PATH] [--scene pybullet|procedural] [--size 128]
        [--frames 8] [--clips 6] [--preset rlbench] [--corruption flicker|noise|flicker_sharp]
        [--no-timing] [--solver default|paper|tol_only]

Scenes: `pybullet` (default): 8 consecutive frames (10 fps) of PyBullet expert episodes, the front
camera, one task per clip (pick_and_place, push_button, open_drawer, ...), exact flow from the links'
motion; `procedural`: the procedural source's table and spheres, one moving.

Depth and normals are corrupted like generated videos (per-frame scale/shift flicker, blur, noise),
then reconstructed with: raw depth, per-frame integration only, + consistency, + regularisation.
Reports AbsRel, delta1 (absolute, no alignment), normal errors of the depth-derived normals, Chamfer L1
(mm) against the ground-truth point cloud, and temporal flicker (std over frames of the median
log-depth error on background pixels). Timing: seconds per frame at 256x256 and 480x640.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from dataengine.geometry import depth_to_normals  # noqa: E402
from world_model.common import metrics as M  # noqa: E402
from world_model.reconstruct.pointcloud import frame_points  # noqa: E402
from world_model.reconstruct.synthetic import corrupt, procedural_clip, pybullet_clip  # noqa: E402
from world_model.reconstruct.temporal import SOLVER_PAPER, reconstruct_clip  # noqa: E402

# --solver: reconstruct_clip's default, the paper's, or the default's energy tolerance with the paper's CG
SOLVERS = {"default": {}, "paper": SOLVER_PAPER, "tol_only": dict(SOLVER_PAPER, tol=1e-3)}

VARIANTS = {"integration": dict(use_consistency=False, use_regularisation=False),
            "+consistency": dict(use_consistency=True, use_regularisation=False),
            "+regularisation": dict(use_consistency=True, use_regularisation=True)}


def evaluate(clip, D) -> dict:
    # Scored where the ground truth is complete (depth and normal): the PyBullet source marks robot
    # pixels whose normal it could not compute as invalid, and those stay out of every variant.
    ok = clip.valid
    D = np.where(ok, D, 0.0)
    T = len(D)
    ar = [M.abs_rel(D[t], clip.depth[t], ok[t]) for t in range(T)]
    still, moving = ok & ~clip.moving, ok & clip.moving
    ar_still = [M.abs_rel(D[t], clip.depth[t], still[t]) for t in range(T) if still[t].any()]
    ar_moving = [M.abs_rel(D[t], clip.depth[t], moving[t]) for t in range(T) if moving[t].any()]
    d1 = [M.delta1(D[t], clip.depth[t], ok[t]) for t in range(T)]
    nm = [M.normal_metrics(depth_to_normals(D[t].astype(np.float32), clip.K), clip.normal[t], ok[t])
          for t in range(T)]
    ch = [M.chamfer_l1(frame_points(D[t], clip.K, clip.T_world_cam[t], clip.rgb[t])[0],
                       frame_points(clip.depth[t], clip.K, clip.T_world_cam[t], clip.rgb[t])[0])
          for t in range(T)]
    bg = ok & ~clip.moving
    with np.errstate(divide="ignore", invalid="ignore"):
        med = [np.median(np.log(D[t][bg[t]] / clip.depth[t][bg[t]])) for t in range(T)]
    return {"abs_rel": float(np.mean(ar)), "abs_rel_static": float(np.mean(ar_still)),
            "abs_rel_moving": float(np.mean(ar_moving)) if ar_moving else float("nan"),
            "delta1": float(np.mean(d1)),
            "normal_mean_deg": float(np.mean([n["mean_deg"] for n in nm])),
            "normal_pct_11_25": float(np.mean([n["pct_11_25"] for n in nm])),
            "chamfer_l1_mm": 1000 * float(np.mean(ch)), "flicker": float(np.std(med))}


CORRUPTIONS = {"flicker": {},  # per-frame scale +-5 %, shift +-2 cm, blur, 1 % noise, 3 deg normals
               "noise": dict(flicker=0.0, shift=0.0, noise=0.03),  # no scale flicker, 3 % noise
               "flicker_sharp": dict(blur_px=0.0)}  # flicker without the blur (thin parts intact)


TASKS = ["pick_and_place", "push_button", "open_drawer", "stack_blocks", "close_box", "lid_off"]


def make_clip(scene, seed, frames, height, width, subsample=False):
    if scene == "procedural":
        return procedural_clip(frames=frames, height=height, width=width, seed=seed)
    return pybullet_clip(frames=frames, height=height, width=width, seed=seed,
                         task=TASKS[seed % len(TASKS)], subsample=subsample)


def ablation(size, frames, clips, preset, corruption="flicker", scene="pybullet", solver="default") -> dict:
    rows = {k: [] for k in ["raw", *VARIANTS]}
    for seed in range(clips):
        clip = make_clip(scene, seed, frames, size, size)
        d, n = corrupt(clip.depth, clip.normal, seed=100 + seed, **CORRUPTIONS[corruption])
        rows["raw"].append(evaluate(clip, d))
        for name, kw in VARIANTS.items():
            res = reconstruct_clip(clip.rgb, d, n, clip.K, clip.T_world_cam, flow=clip.flow,
                                   valid=clip.valid, preset=preset, make_points=False, **kw, **SOLVERS[solver])
            rows[name].append(evaluate(clip, res.depth))
    return {k: {m: float(np.nanmean([r[m] for r in v])) for m in v[0]} for k, v in rows.items()}


def timing(size_hw, frames=3, scene="pybullet", solver="default") -> dict:
    clip = make_clip(scene, 0, frames, *size_hw, subsample=True)
    d, n = corrupt(clip.depth, clip.normal, seed=0)
    res = reconstruct_clip(clip.rgb, d, n, clip.K, clip.T_world_cam, flow=clip.flow, valid=clip.valid,
                           make_points=False, **SOLVERS[solver])
    return {"seconds_per_frame": float(np.mean(res.seconds_per_frame)),
            "first_frame_s": res.seconds_per_frame[0], "iterations": res.iterations}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--scene", default="pybullet", choices=["pybullet", "procedural"])
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--clips", type=int, default=6)
    ap.add_argument("--preset", default="rlbench")
    ap.add_argument("--corruption", default="flicker", choices=sorted(CORRUPTIONS))
    ap.add_argument("--no-timing", action="store_true")
    ap.add_argument("--solver", default="default", choices=sorted(SOLVERS),
                    help="reconstruct_clip's default settings, or the paper's (init from the given depth, tol 1e-4)")
    args = ap.parse_args(argv)
    from world_model.outputs_guard import exit_on_bad_json_output

    exit_on_bad_json_output(args.json)   # before the work: never replaces a dataset's or run's file
    res = ablation(args.size, args.frames, args.clips, args.preset, args.corruption, args.scene, args.solver)
    keys = list(next(iter(res.values())))
    print(f"{'variant':16s} " + " ".join(f"{k:>16s}" for k in keys))
    for name, r in res.items():
        print(f"{name:16s} " + " ".join(f"{r[k]:16.4f}" for k in keys))
    report = {"ablation": res, "scene": args.scene, "size": args.size, "frames": args.frames, "clips": args.clips,
              "preset": args.preset, "corruption": args.corruption, "solver": args.solver}
    if not args.no_timing:
        report["timing"] = {f"{h}x{w}": timing((h, w), scene=args.scene, solver=args.solver)
                            for h, w in ((256, 256), (480, 640))}
        for k, v in report["timing"].items():
            print(f"time per frame at {k}: {v['seconds_per_frame']:.2f} s (IRLS its {v['iterations']})")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
