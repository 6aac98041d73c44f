"""Held-out quality of one world-model run's saved checkpoints against its training steps: the curve
that says what more steps buy, and, extrapolated, what a missing margin over copying the first
frame would take.

    python benchmarks/world_model_steps.py RUN [--data data/world_model] [--steps 500 1000 ...]
                                           [--points 8] [--clips 32] [--json OUT] [--plot PNG]

Each chosen checkpoint (default: --points of the run's checkpoints, spaced evenly in log steps, the
last included) predicts the same --clips held-out clips (the val split) with the 1-step mean
prediction, scored as benchmarks/rgbdn_world_model.py scores them (moving pixels: PSNR, depth
AbsRel, normal angle) plus Table 2's whole-frame SSIM (frames 1..), each against copying the first
frame in the same run. The margins (model against copy; PSNR and SSIM up, AbsRel and angle down)
are fitted as a line in log10(steps) over the second half of the points, and the steps at which
each fitted line reaches the issue's target margin are printed: an extrapolation, said as one.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

from dataengine.errors import DataEngineError, InputError

# the targets of issue #36: PSNR +1 dB, AbsRel -20 % relative, normals -2 deg, SSIM above copy
TARGETS = {"psnr": 1.0, "abs_rel": -0.20, "normal_deg": -2.0, "ssim": 0.0}
RELATIVE = {"abs_rel"}
HIGHER = {"psnr", "ssim"}          # better when higher; the others when lower


def checkpoint_steps(run: Path) -> list[int]:
    steps = sorted(int(p.name.split("-")[1]) for p in (run / "checkpoints").glob("step-*")
                   if (p / "config.json").is_file())
    if not steps:
        raise InputError(f"{run}: no complete checkpoints under checkpoints/ (a world-model run folder?)")
    return steps


def choose(steps: list[int], points: int) -> list[int]:
    """`points` of `steps` evenly spaced in log steps, the last always included."""
    targets = np.logspace(np.log10(steps[0]), np.log10(steps[-1]), points)
    return sorted({min(steps, key=lambda s: abs(np.log(s) - np.log(t))) for t in targets} | {steps[-1]})


def view_of(run: Path, step: int, tmp: Path) -> Path:
    """A run folder whose latest checkpoint is RUN's step `step` (a link; nothing is copied)."""
    view = tmp / f"step_{step}"
    (view / "checkpoints").mkdir(parents=True)
    name = f"step-{step:06d}"
    (view / "checkpoints" / name).symlink_to((run / "checkpoints" / name).resolve())
    (view / "checkpoints" / "latest").write_text(name)
    return view


def score_checkpoint(view: Path, items: list[dict]) -> dict:
    from world_model.diffusion import moving_pixels as E
    from world_model.diffusion.runs import load_pipeline
    from world_model.eval.table2 import rgb_scores

    pipe = load_pipeline(view)
    rows = {"model": [], "copy_first_frame": []}
    for i, item in enumerate(items):
        mask, gt = E.moving_mask(item), item["rgb"].permute(0, 2, 3, 1).numpy()
        for who, pred in (("model", pipe.predict_clip(item, seed=i, steps=1)),
                          ("copy_first_frame", E.copy_first_frame(item))):
            row = E.score(pred, item, mask)
            row["ssim"] = rgb_scores(pred["rgb"], gt)["ssim"]
            rows[who].append(row)
    return {who: {m: round(float(np.nanmean([r[m] for r in rs])), 4) for m in ("psnr", "abs_rel", "normal_deg", "ssim")}
            for who, rs in rows.items()}


def margin(row: dict, metric: str) -> float:
    m, c = row["model"][metric], row["copy_first_frame"][metric]
    return (m - c) / c if metric in RELATIVE else m - c


def extrapolate(rows: list[dict]) -> dict:
    """Per metric: the fitted margin per decade of steps (second half of the points) and the steps
    where the fitted line meets the target (None where it moves away from it)."""
    half = rows[len(rows) // 2:] if len(rows) >= 4 else rows
    x = np.log10([r["step"] for r in half])
    out = {}
    for metric, target in TARGETS.items():
        y = np.array([margin(r, metric) for r in half])
        slope, icpt = np.polyfit(x, y, 1) if len(half) > 1 and np.ptp(x) > 0 else (0.0, float(y[-1]))
        now = margin(rows[-1], metric)
        met = now > target if metric in HIGHER else now < target
        toward = slope > 0 if metric in HIGHER else slope < 0
        steps = None if met or not toward else round(float(10 ** ((target - icpt) / slope)))
        out[metric] = {"target_margin": target, "margin_now": round(now, 4), "per_decade": round(float(slope), 4),
                       "met": bool(met), "steps_to_target": steps}
    return out


def plot(rows: list[dict], path: Path) -> None:
    import cv2

    from dataengine.shards import atomic_write_bytes
    from world_model.common.curve_plot import curve_panel

    W, H, pad = 380, 300, 55
    img = np.full((H, 4 * W, 3), 255, np.uint8)
    xs = np.log10([r["step"] for r in rows])
    for k, (metric, title) in enumerate((("psnr", "PSNR dB moving px"), ("abs_rel", "AbsRel moving px"),
                                         ("normal_deg", "normal deg moving px"), ("ssim", "SSIM whole frames"))):
        series = {who: np.array([r[who][metric] for r in rows], float) for who in ("model", "copy_first_frame")}
        curve_panel(img[:, k * W:(k + 1) * W], xs, series, title, [r["step"] for r in rows], pad, "training steps")
    ok, buf = cv2.imencode(".png", img)
    atomic_write_bytes(path, buf.tobytes())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--data", type=Path, default=Path("data/world_model"))
    ap.add_argument("--steps", type=int, nargs="+", help="checkpoint steps to score (default: --points of them)")
    ap.add_argument("--points", type=int, default=8)
    ap.add_argument("--clips", type=int, default=32)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--plot", type=Path, help="default: beside --json, .png")
    args = ap.parse_args(argv)
    from dataengine import open_dataset
    from world_model.outputs_guard import exit_on_bad_json_output

    exit_on_bad_json_output(args.json)
    torch.set_num_threads(1)
    try:
        saved = checkpoint_steps(args.run)
        missing = sorted(set(args.steps or []) - set(saved))
        if missing:
            raise InputError(f"{args.run}: no checkpoint at steps {missing} (saved: {saved[0]} .. {saved[-1]})")
        steps = sorted(set(args.steps)) if args.steps else choose(saved, args.points)
        cfg = json.loads((args.run / "train_config.json").read_text())["train"]
        ds = open_dataset(str(args.data), split="val", modalities=["rgb", "depth", "normal"],
                          num_frames=cfg["frames"], resize=(cfg["height"], cfg["width"]))
        items = list(itertools.islice(iter(ds), args.clips))
        rows = []
        with tempfile.TemporaryDirectory(prefix="wm_steps_") as tmp:
            for step in steps:
                rows.append({"step": step, **score_checkpoint(view_of(args.run, step, Path(tmp)), items)})
                print(f"step {step}: {rows[-1]}", flush=True)
    except DataEngineError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return getattr(exc, "exit_code", 2)
    fit = extrapolate(rows)
    print_table(rows, fit, len(items))
    out = {"run": str(args.run), "data": str(args.data), "clips": len(items), "rows": rows, "extrapolation": fit}
    path = args.plot or (args.json.with_suffix(".png") if args.json else None)
    if path:
        plot(rows, path)
        out["plot"] = str(path)
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


def print_table(rows: list[dict], fit: dict, clips: int) -> None:
    print(f"\nheld-out ({clips} val clips), 1-step mean prediction; model / copy the first frame\n")
    print("| steps | PSNR moving px (dB) | AbsRel moving px | normal moving px (deg) | SSIM whole frames |")
    print("|---|---|---|---|---|")
    for r in rows:
        cell = lambda m, f: f"{r['model'][m]:{f}} / {r['copy_first_frame'][m]:{f}}"  # noqa: E731
        print(f"| {r['step']} | {cell('psnr', '.2f')} | {cell('abs_rel', '.3f')} | {cell('normal_deg', '.1f')} | "
              f"{cell('ssim', '.3f')} |")
    print("\n| metric | target margin | margin now | per decade of steps (fit) | steps to target (extrapolated) |")
    print("|---|---|---|---|---|")
    for metric, f in fit.items():
        reach = "met" if f["met"] else (f"{f['steps_to_target']:,}" if f["steps_to_target"] else "not on this trend")
        print(f"| {metric} | {f['target_margin']} | {f['margin_now']} | {f['per_decade']} | {reach} |")


if __name__ == "__main__":
    sys.exit(main())
