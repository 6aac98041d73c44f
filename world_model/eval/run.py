"""`world-model evaluate RUN DATA --table 2|3 ... --json OUT [--report DIR]` (table2.py and table3.py
say what is measured). `--report DIR` writes the table as Markdown and side-by-side videos of the
best and the worst clip by the model's PSNR: for Table 2 prediction over truth (RGB | depth |
normals), for Table 3 each method's rendered novel views beside the real ones (report3.py)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from dataengine.api import InputError

from .fvd import summary_line as fvd_line


def add_arguments(p: argparse.ArgumentParser) -> None:
    from world_model import arg_bounds as B

    p.add_argument("run", type=Path, help="a training run folder (world-model train)")
    p.add_argument("data", help="dataset folder, manifest or shard")
    p.add_argument("--table", type=int, required=True, choices=[2, 3], help="which of the paper's tables")
    p.add_argument("--samples-per-clip", type=B.int_in(1, B.MAX_SAMPLES_PER_CLIP), default=1,
                   help=f"sampled futures per clip (paper: 10; at most {B.MAX_SAMPLES_PER_CLIP})")
    p.add_argument("--clips", type=B.int_in(1, B.MAX_CLIPS), help="at most N clips")
    p.add_argument("--split", default="val", type=B.text, help="the held-out split (default val)")
    p.add_argument("--steps", type=B.int_in(1, B.MAX_STEPS), help=f"sampling steps, at most {B.MAX_STEPS} "
                                                                    "(default 50)")
    p.add_argument("--json", type=Path, required=True, help="write every row and the means here (a metric "
                   "that could not be computed is null: JSON has no NaN)")
    p.add_argument("--report", type=Path, help="a folder for the Markdown table and videos")
    b = p.add_argument_group("Table 2 baselines (table2.py; the same clips and seeds as the model)")
    b.add_argument("--rgb-only", type=Path, help="the RGB-only twin's run (world-model train --modalities rgb): "
                   "its samples with depth and normals from the estimators below")
    b.add_argument("--estimator", type=Path, help="a trained frame-estimator folder: the offline stand-in for "
                   "the estimators not given by weights (eval/baselines/frame_estimator.py)")
    b.add_argument("--depth-weights", help="a local Depth Anything (transformers) or Marigold depth folder")
    b.add_argument("--normal-weights", help="a local Marigold normals folder")
    b.add_argument("--pointe", type=Path, help="a trained 4D Point-E run (world_model.pointe): its Chamfer L1")
    b.add_argument("--refine", choices=["none", "bini"], default="none",
                   help="point clouds from depth refined by BiNI with the predicted normals (default none)")
    t3 = p.add_argument_group("Table 3 (table3.py: novel views of the source camera's 4D reconstruction)")
    t3.add_argument("--source-camera", default="front", help="the monocular input camera (default front)")
    t3.add_argument("--views", nargs="+", help="the cameras to render into (default: every other camera)")
    p.add_argument("--i3d", type=Path, help="local I3D state dict for FVD (eval/fvd.py lists the layouts); "
                                            "without it FVD is skipped")


def run(args) -> int:
    if args.samples_per_clip < 1 or (args.clips is not None and args.clips < 1):
        raise InputError("--samples-per-clip and --clips must be at least 1")
    check_outputs(args)
    if args.table == 3:
        return run_table3(args)
    from .table2 import Baselines, evaluate_table2

    extra = Baselines.build(args.rgb_only, args.estimator, args.depth_weights, args.normal_weights, args.pointe,
                            args.refine)
    result = evaluate_table2(args.run, args.data, args.split, args.samples_per_clip, args.clips, args.steps,
                             args.i3d, extra, progress=True)
    videos = result.pop("_videos")
    _write_json(args.json, result)
    print(result["table"])
    print(fvd_line(result["fvd"]))
    if args.report:
        write_report(args.report, result, videos)
        print(f"report in {args.report}")
    return 0


def run_table3(args) -> int:
    from .report3 import write_report3
    from .table3 import evaluate_table3

    estimators = None
    if args.estimator or args.depth_weights or args.normal_weights:
        from .baselines.posthoc import PosthocEstimators

        estimators = PosthocEstimators(args.estimator, args.depth_weights, args.normal_weights)
    result = evaluate_table3(args.run, args.data, args.split, args.samples_per_clip, args.clips, args.steps,
                             args.source_camera, args.views, estimators, progress=True)
    videos = result.pop("_videos")
    _write_json(args.json, result)
    print(result["table"])
    print(f"LPIPS {result['lpips']}\nestimators only: {result['estimators_only']}")
    if args.report:
        write_report3(args.report, result, videos)
        print(f"report in {args.report}")
    return 0


def check_outputs(args) -> None:
    """--json and --report, before any work: neither replaces a dataset's or run's files."""
    from world_model.outputs_guard import check_json_output, check_owned_folder

    check_json_output(args.json, "--json")
    if args.report is not None:
        check_owned_folder(args.report, "--report", [args.run, args.data])


def _write_json(path: Path, result: dict) -> None:
    """Under a temporary name, then renamed: a killed run never leaves half a JSON. NaN and inf
    (a metric without moving pixels or metric depth) become null, and `nulls` says how many."""
    from dataengine.api import atomic_write_bytes

    doc, count = finite_json(result)
    if count:
        doc["nulls"] = {"count": count, "meaning": "a metric that could not be computed (no moving pixels, "
                        "no metric depth or normals, or a non-finite value): JSON has no NaN or Infinity"}
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, json.dumps(doc, indent=1, allow_nan=False, default=float).encode())


def finite_json(value):
    """(value with every NaN / inf float, NumPy scalars included, replaced by None, how many)."""
    if isinstance(value, dict):
        pairs = [(k, finite_json(v)) for k, v in value.items()]
        return {k: v for k, (v, _) in pairs}, sum(n for _, (_, n) in pairs)
    if isinstance(value, (list, tuple)):
        parts = [finite_json(v) for v in value]
        return [v for v, _ in parts], sum(n for _, n in parts)
    if isinstance(value, (float, np.floating)):
        return (float(value), 0) if np.isfinite(value) else (None, 1)
    if isinstance(value, np.integer):
        return int(value), 0
    if isinstance(value, np.ndarray):
        return finite_json(value.tolist())
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):   # a 0-d tensor or array
        return finite_json(value.item())
    return value, 0


def write_report(folder: Path, result: dict, videos: list) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "table2.md").write_text(f"# Table 2: {result['data']} ({result['split']}), run {result['run']}\n\n"
                                      + result["table"] + "\n\n" + fvd_line(result["fvd"]) + "\n")
    model_rows = [r for r in result["rows"] if r["method"] == "model" and r["seed"] == 0]
    if not model_rows:
        return
    order = sorted(model_rows, key=lambda r: r["psnr"])
    by_key = {truth["key"]: (truth, pred) for truth, pred in videos}
    for label, row in (("worst", order[0]), ("best", order[-1])):
        truth, pred = by_key[row["key"]]
        _side_by_side(folder / f"{label}_{_safe(row['key'])}.mp4", pred, truth)


def _side_by_side(path: Path, pred: dict, truth: dict) -> None:
    import cv2

    from dataengine.api import normals_to_rgb

    T, H, W = truth["rgb"].shape[:3]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 4.0, (3 * W, 2 * H))
    for t in range(T):
        rows = []
        for v in (pred, truth):
            d = v["depth"] if v is pred else _relative(truth["depth"])
            grey = np.repeat(((1 - np.clip(d[t], 0, 1)) * 255).astype(np.uint8)[..., None], 3, axis=2) \
                if d is not None else np.zeros((H, W, 3), np.uint8)
            n = normals_to_rgb(v["normal"][t]) if v.get("normal") is not None else np.zeros((H, W, 3), np.uint8)
            rows.append(np.concatenate([v["rgb"][t], grey, n], axis=1))
        writer.write(cv2.cvtColor(np.concatenate(rows, axis=0), cv2.COLOR_RGB2BGR))
    writer.release()


def _relative(depth):
    if depth is None:
        return None
    ok = depth > 0
    return np.where(ok, (depth - depth[ok].min()) / max(np.ptp(depth[ok]), 1e-9), 1.0) if ok.any() else depth


def _safe(key: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "-" for c in key)[:60]
