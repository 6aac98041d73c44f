"""4D reconstruction speed and quality on generated (TesserAct) clips, beside a PyBullet clip with truth.

    python benchmarks/reconstruct_real.py [--videos DIR | --real DATA] [--sizes 240x320 480x640]
        [--frames 6] [--clips 2] [--variants paper fast] [--full-clip] [--json PATH]

Real clips: TesserAct's published RGB-DN videos (49 frames, [RGB | 1 - relative depth | normals],
`results/*.mp4` of github.com/CloudEngineHub/TesserAct), read through the `rgbdn_video` source
(`--videos DIR` builds a dataset from them in a temporary folder; `--real DATA` reads one already
built), the first `--frames` consecutive frames of the first `--clips` clips at each size, DIS flow,
near/far fitted from the normals. No truth there, so quality is agreement: median angle between the
normals of the refined depth and the given normals, Spearman rank correlation with the given depth
(depth order kept). Synthetic clip with truth (same layout of problem): a PyBullet pick-and-place
clip (front camera, `--frames` frames spread over the episode) made relative in [0, 1] after the
generated-video corruption (scale flicker, blur, noise, 3 deg normal noise): AbsRel after the one
global scale relative depth leaves open, on all and on moving pixels, normal error against the truth.

Variants (solver settings, all in this run): `paper` is the previous default (IRLS from the given
depth, energy tolerance 1e-4, inner CG 1e-4, up to 100 iterations); `fast` is the current default of
reconstruct_clip / `world-model reconstruct` (see docs/reconstruction.md). Stages: DIS flow, the
near/far fit and the solve (the rest) are timed apart. --full-clip adds one whole 49-frame clip at
the first size with the current default. Timings: wall seconds and, for the solve, CPU seconds
(one thread: OMP_NUM_THREADS=1), which on a shared machine is what a free core would take.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from dataengine.geometry import depth_to_normals  # noqa: E402
from world_model.common import metrics as M  # noqa: E402
from world_model.reconstruct.flow import backward_flows  # noqa: E402
from world_model.reconstruct.near_far import choose_range  # noqa: E402
from world_model.reconstruct.synthetic import corrupt, pybullet_clip  # noqa: E402
from world_model.reconstruct.temporal import SOLVER_PAPER, reconstruct_clip  # noqa: E402

VARIANTS = {"paper": SOLVER_PAPER, "fast": {},
            # levers measured on the way to the default (docs/design/normal_integration_solver.md):
            "tol1e-3": dict(SOLVER_PAPER, tol=1e-3), "warm": dict(SOLVER_PAPER, init="previous"),
            "warm_tol1e-3": dict(SOLVER_PAPER, init="previous", tol=1e-3),
            "fast_warm": dict(init="previous"),
            "cap30": dict(SOLVER_PAPER, max_iter=30)}


def _angle_deg(a, b, ok):
    cos = np.clip(np.sum(a[ok] * b[ok], axis=-1), -1, 1)
    return np.degrees(np.arccos(cos))


def _spearman(a, b):
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    return float(np.corrcoef(ra, rb)[0, 1])


def agreement(res, given, normal, K) -> dict:
    """Quality without truth: normals of the refined depth against the given ones; depth order."""
    deg, rho = [], []
    for t in range(len(res.depth)):
        ok = (res.depth[t] > 0) & (np.linalg.norm(normal[t], axis=-1) > 0.5)
        deg.append(_angle_deg(depth_to_normals(res.depth[t].astype(np.float32), K), normal[t], ok))
        rho.append(_spearman(res.depth[t][ok], given[t][ok]))
    return {"normal_median_deg": float(np.median(np.concatenate(deg))), "spearman": float(np.mean(rho))}


def solve(rgb, depth, normal, K, kind, variant, valid=None, flow=None) -> tuple:
    """(result, stage seconds, depth range) with the stages timed apart."""
    t0 = time.perf_counter()
    rng = choose_range(depth, normal, K, kind, valid=valid)
    t1 = time.perf_counter()
    if flow is None:
        backward_flows(rgb)             # timed apart; reconstruct_clip computes it again
    t2, c2 = time.perf_counter(), time.process_time()
    res = reconstruct_clip(rgb, depth, normal, K, np.tile(np.eye(4), (len(depth), 1, 1)), flow=flow,
                           depth_kind=kind, near=rng.near, far=rng.far, valid=valid, make_points=False,
                           **VARIANTS[variant])
    t3, c3 = time.perf_counter(), time.process_time()
    flow_s = t2 - t1
    # CPU seconds beside wall seconds: on the shared machine (load 10+ on 2 cores) wall time mostly
    # measures the other jobs; the solve is one thread, so CPU time is what a free core would take.
    stages = {"fit_s": t1 - t0, "flow_s": flow_s, "solve_s": max(t3 - t2 - flow_s, 0.0),
              "solve_cpu_s": max(c3 - c2 - flow_s, 0.0)}
    return res, stages, rng


def _row(res, stages, T) -> dict:
    return {"seconds_per_frame": (stages["flow_s"] + stages["solve_s"] + stages["fit_s"]) / T,
            "solve_seconds_per_frame": stages["solve_s"] / T, "solve_cpu_s_per_frame": stages["solve_cpu_s"] / T,
            "fit_s": stages["fit_s"],
            "flow_s_per_frame": stages["flow_s"] / T,
            "irls_per_frame": float(np.mean(res.iterations)), "cg_per_frame": float(np.mean(res.cg_iterations))}


def real_clips(data, size, frames, clips):
    from dataengine import open_dataset

    ds = open_dataset(str(data), modalities=["rgb", "depth", "normal"], with_meta=True, resize=size)
    for n, it in enumerate(ds):
        if n >= clips:
            return
        sl = slice(0, frames)
        yield (str(it["key"]), it["rgb"].numpy().transpose(0, 2, 3, 1)[sl].astype(np.uint8),
               it["depth"].numpy()[sl, 0].astype(np.float64),
               it["normal"].numpy().transpose(0, 2, 3, 1)[sl].astype(np.float64), it["K"].numpy(),
               str(it.get("depth_kind", "relative")))


def bench_real(data, size, frames, clips, variants) -> list:
    rows = []
    for key, rgb, depth, normal, K, kind in real_clips(data, size, frames, clips):
        for v in variants:
            res, stages, rng = solve(rgb, depth, normal, K, kind, v)
            given = rng.near + np.clip(depth, 0, 1) * (rng.far - rng.near)
            rows.append({"clip": key, "size": f"{size[1]}x{size[0]}", "variant": v, "frames": len(depth),
                         "far_over_near": rng.far / rng.near, **_row(res, stages, len(depth)),
                         **agreement(res, given, normal, K)})
            _print_row(rows[-1])
    return rows


def synthetic_clip(size, frames):
    """A PyBullet clip made to look generated: corrupted, then relative depth in [0, 1]."""
    c = pybullet_clip(frames=frames, height=size[0], width=size[1], subsample=True)
    d, n = corrupt(c.depth, c.normal, seed=0)
    ok = c.valid
    lo, hi = d[ok].min(), d[ok].max()
    rel = np.where(ok, (d - lo) / (hi - lo), 0.0)
    return c, rel, np.where(ok[..., None], n, 0.0)


def truth_scores(c, D) -> dict:
    ok = c.valid & (D > 0)
    s = np.median(c.depth[ok] / D[ok])                 # the one scale relative depth leaves open
    ar = [M.abs_rel(s * D[t], c.depth[t], ok[t]) for t in range(len(D))]
    mv = [M.abs_rel(s * D[t], c.depth[t], ok[t] & c.moving[t]) for t in range(len(D)) if (ok[t] & c.moving[t]).any()]
    deg = [_angle_deg(depth_to_normals(D[t].astype(np.float32), c.K), c.normal[t], ok[t]) for t in range(len(D))]
    return {"abs_rel": float(np.mean(ar)), "abs_rel_moving": float(np.mean(mv)) if mv else float("nan"),
            "normal_median_deg_vs_truth": float(np.median(np.concatenate(deg)))}


def bench_synthetic(size, frames, variants) -> list:
    c, rel, normal = synthetic_clip(size, frames)
    rows = []
    for v in variants:
        res, stages, rng = solve(c.rgb, rel, normal, c.K, "relative", v, valid=c.valid, flow=c.flow)
        rows.append({"clip": "pybullet_pick_and_place", "size": f"{size[1]}x{size[0]}", "variant": v,
                     "frames": frames, "far_over_near": rng.far / rng.near, **_row(res, stages, frames),
                     **truth_scores(c, res.depth)})
        _print_row(rows[-1])
    return rows


COLS = ["clip", "size", "variant", "seconds_per_frame", "solve_seconds_per_frame", "solve_cpu_s_per_frame",
        "flow_s_per_frame", "fit_s",
        "irls_per_frame", "cg_per_frame", "normal_median_deg", "spearman", "abs_rel", "abs_rel_moving",
        "normal_median_deg_vs_truth"]


def _fmt(v):
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def _print_row(row) -> None:
    print("| " + " | ".join(_fmt(row.get(c, "")) for c in COLS) + " |", flush=True)


def build_from_videos(videos: Path, out: Path) -> Path:
    """A dataset of the side-by-side videos (rgbdn_video source, no annotators: DIS flow later)."""
    from dataengine.build import build
    from dataengine.recipe import parse_recipe

    recipe = {"name": "tesseract_results", "seed": 0,
              "sources": [{"name": "tesseract", "type": "rgbdn_video",
                           "params": {"paths": [str(videos)], "instruction": "do the task", "fov_deg": 60}}],
              "splits": {"train": 1.0}, "encoding": {"rgb": "png", "depth": "png16", "normal": "png16"},
              "executor": {"type": "local", "workers": 1}}
    build(parse_recipe(recipe), out, progress=False)
    return out


def full_clip(data, size) -> dict:
    """One whole clip (all 49 frames) at this size with the current default, wall time in all."""
    key, rgb, depth, normal, K, kind = next(real_clips(data, size, 10_000, 1))
    t0, c0 = time.perf_counter(), time.process_time()
    res, stages, rng = solve(rgb, depth, normal, K, kind, "fast")
    wall = time.perf_counter() - t0 - stages["flow_s"]      # the flow was computed twice
    cpu = time.process_time() - c0 - stages["flow_s"]
    row = {"clip": key, "size": f"{size[1]}x{size[0]}", "frames": len(depth), "wall_s": wall, "cpu_s": cpu,
           "irls_per_frame": float(np.mean(res.iterations)), "far_over_near": rng.far / rng.near}
    print(f"whole clip {key} at {row['size']}: {len(depth)} frames in {wall:.1f} s wall, {cpu:.1f} s CPU "
          f"({wall / len(depth):.2f} s/frame, {row['irls_per_frame']:.1f} IRLS its/frame)", flush=True)
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--videos", type=Path, help="folder of TesserAct's side-by-side RGB-DN mp4s")
    ap.add_argument("--real", type=Path, help="a dataset built from them (instead of --videos)")
    ap.add_argument("--sizes", nargs="+", default=["240x320", "480x640"], help="HxW")
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--clips", type=int, default=2)
    ap.add_argument("--variants", nargs="+", default=["paper", "fast", "fast_warm"], choices=list(VARIANTS))
    ap.add_argument("--no-synthetic", action="store_true")
    ap.add_argument("--full-clip", action="store_true", help="also one whole clip at the first size")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    from world_model.outputs_guard import exit_on_bad_json_output

    exit_on_bad_json_output(args.json)   # before the work: never replaces a dataset's or run's file
    sizes = [tuple(int(x) for x in s.split("x")) for s in args.sizes]
    out = {"rows": [], "synthetic": [], "full_clip": None, "variants": {k: str(v) for k, v in VARIANTS.items()}}
    print("| " + " | ".join(COLS) + " |\n|" + "---|" * len(COLS))
    with tempfile.TemporaryDirectory() as tmp:
        data = args.real or (build_from_videos(args.videos, Path(tmp) / "ds") if args.videos else None)
        for size in sizes:
            if data is not None:
                out["rows"] += bench_real(data, size, args.frames, args.clips, args.variants)
            if not args.no_synthetic:
                out["synthetic"] += bench_synthetic(size, args.frames, args.variants)
        if args.full_clip and data is not None:
            out["full_clip"] = full_clip(data, sizes[0])
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
