"""The paper's Table 2 (and, with --tables 2 3, Table 3) on this project's data with every baseline, in
one run on the same clips and seeds: the tiny RGB-DN preset, its RGB-only twin with post-hoc depth and
normals (the offline stand-in estimator, or --depth-weights/--normal-weights), 4D Point-E, copying the
first frame and the oracle.

    nice -n 10 python benchmarks/table2.py [--data data/quickstart] [--reuse DIR] [--steps 2000]
                  [--pointe-steps 2000] [--clips 32] [--samples-per-clip 2] [--refine bini]
                  [--tables 2 3] [--json out.json]

Training (skipped for what DIR already holds with --reuse): the tiny preset and its twin
(`--modalities rgb`) for --steps optimizer steps each on the train split, the stand-in estimator for
the same steps over the same clips per batch, and 4D Point-E for --pointe-steps. The data is a built
dataset with train and val splits (default: the quickstart recipe, built here if missing). Prints
training minutes per model, the evaluation time for the clips and K asked, and that time
extrapolated to K = 10 (the sampled methods' share scales with K; copy and oracle do not).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from world_model.eval.table2 import Baselines, evaluate_table2

ROOT = Path(__file__).resolve().parents[1]

SAMPLED = ("model", "rgb_only_estimators", "pointe_4d")


def ensure_data(path: Path) -> str:
    if (path / "manifest.json").is_file():
        return str(path)
    from dataengine.build import build
    from dataengine.recipe import load_recipe

    build(load_recipe(ROOT / "recipes" / "quickstart.yaml"), path, progress=True)
    return str(path)


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return round((time.perf_counter() - t0) / 60, 2)


def train_all(data: str, runs: Path, steps: int, pointe_steps: int) -> dict:
    """Train what `runs` lacks; minutes per model (None: reused)."""
    from world_model.diffusion.train import TRAIN_PRESETS, train
    from world_model.eval.baselines.frame_estimator import FrameEstimatorConfig, train_frame_estimator
    from world_model.pointe.train import PointETrainConfig, train_pointe

    tiny = TRAIN_PRESETS["tiny"]
    size = dict(clip_frames=tiny.frames, height=tiny.height, width=tiny.width)
    jobs = {"tiny": lambda out: train(data, out, tiny, steps),
            "tiny_rgb": lambda out: train(data, out, replace(tiny, modalities=("rgb",)), steps),
            "estimator": lambda out: train_frame_estimator(data, out, FrameEstimatorConfig(
                **size, batch_size=tiny.batch_size), steps),
            "pointe": lambda out: train_pointe(data, out, PointETrainConfig(**size), pointe_steps)}
    if pointe_steps == 0:
        del jobs["pointe"]              # --pointe-steps 0: no 4D Point-E row
    minutes = {}
    for name, job in jobs.items():
        out = runs / name
        minutes[name] = None if (out / "checkpoints" / "latest").is_file() else _timed(lambda: job(out))
    return minutes


def extrapolate(result: dict, k: int, to: int = 10) -> float:
    """Evaluation seconds at K = `to` from the rows' own times at K = k."""
    sampled = sum(r["seconds"] for r in result["rows"] if r["method"] in SAMPLED)
    return round(result["seconds"] - sampled + sampled * to / k, 1)


def table3(run: Path, data: str, args, estimators) -> dict | None:
    try:
        from world_model.eval.table3 import evaluate_table3
    except ImportError:
        print("Table 3: world_model.eval.table3 is not there yet")
        return None
    res = evaluate_table3(run, data, "val", args.samples_per_clip, args.clips, args.sample_steps,
                          estimators=estimators, progress=True)
    res.pop("_videos", None)
    print("\n## Table 3\n\n" + res["table"])
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=ROOT / "data" / "quickstart")
    ap.add_argument("--reuse", type=Path, help="runs folder: what it holds is reused, the rest trained into it")
    ap.add_argument("--steps", type=int, default=2000, help="optimizer steps of the tiny preset, twin, estimator")
    ap.add_argument("--pointe-steps", type=int, default=2000, help="4D Point-E's training steps (0: no Point-E row)")
    ap.add_argument("--clips", type=int, default=32, help="held-out clips at most")
    ap.add_argument("--samples-per-clip", type=int, default=2)
    ap.add_argument("--sample-steps", type=int, default=25)
    ap.add_argument("--refine", choices=["none", "bini"], default="bini")
    ap.add_argument("--depth-weights")
    ap.add_argument("--normal-weights")
    ap.add_argument("--tables", nargs="+", type=int, default=[2], choices=[2, 3])
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1: on a shared, loaded "
                    "machine two spinning threads per process ran a tiny step 13x slower than one)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    from world_model.outputs_guard import exit_on_bad_json_output

    exit_on_bad_json_output(args.json)   # before the work: never replaces a dataset's or run's file
    import torch

    torch.set_num_threads(args.threads)
    data = ensure_data(args.data)
    with tempfile.TemporaryDirectory() as tmp:
        runs = args.reuse or Path(tmp)
        runs.mkdir(parents=True, exist_ok=True)
        minutes = train_all(data, runs, args.steps, args.pointe_steps)
        extra = Baselines.build(runs / "tiny_rgb", runs / "estimator", args.depth_weights, args.normal_weights,
                                runs / "pointe" if args.pointe_steps else None, args.refine)
        result = evaluate_table2(runs / "tiny", data, "val", args.samples_per_clip, args.clips, args.sample_steps,
                                 extra=extra, progress=True)
        result.pop("_videos")
        t3 = table3(runs / "tiny", data, args, extra.rgb_only.estimators) if 3 in args.tables else None
    k10 = extrapolate(result, args.samples_per_clip)
    print(f"\ntraining minutes (None: reused): {minutes}; steps {args.steps}, Point-E {args.pointe_steps}")
    if args.pointe_steps:
        print(f"4D Point-E: {result['baselines']['pointe_4d']['parameters']:,} parameters")
    per32 = 32 / max(result["clips"], 1)
    print(f"evaluation of {result['clips']} clips, K = {args.samples_per_clip}, {args.sample_steps} sampling steps, "
          f"refine {args.refine}: {result['seconds'] / 60:.2f} min (K = 10: ~{k10 / 60:.1f} min); per 32 clips "
          f"~{result['seconds'] * per32 / 60:.1f} min (K = 10: ~{k10 * per32 / 60:.1f} min)\n")
    print(result["table"])
    if args.json:
        out = {"training_minutes": minutes, "steps": args.steps, "pointe_steps": args.pointe_steps,
               "evaluation_seconds": result["seconds"], "evaluation_seconds_k10": k10, "table2": result,
               "table3": t3}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
