"""`world-model sample`: predicted futures of dataset clips, from each clip's first frame (RGB,
depth and normals where stored), instruction and robot, written as a dataset folder (one sample per
clip and seed; key `<clip key>-s<seed>`), for evaluation and inspection.

    world-model sample RUN DATA --out DIR [--keys K ...] [--samples N] [--split val] [--seeds 0 1]

The samples carry the clip's intrinsics (resized with the run's frames) and its first camera pose
for every frame (the model predicts images, not camera motion); depth is relative (0 = near).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dataengine.api import InputError
from world_model.arg_bounds import MAX_SEED, distinct
from world_model.outputs_guard import check_new_folder

from .runs import load_pipeline
from .sample import Guidance


def sample_clips(run: Path, data: str, out: Path, keys=None, samples: int | None = None,
                 split: str | None = None, seeds=(0,), steps: int | None = None,
                 guidance: Guidance | None = None) -> Path:
    from dataengine import open_dataset
    from dataengine.api import write_episodes

    check_new_folder(out, "--out")             # before the sampling, not after it
    seeds = distinct(list(seeds), "--seeds")
    if not seeds or not all(isinstance(s, int) and 0 <= s <= MAX_SEED for s in seeds):
        raise InputError(f"--seeds: expected integers from 0 to {MAX_SEED}")
    pipe = load_pipeline(run)
    cfg, ckpt = pipe.config, pipe.checkpoint
    ds = open_dataset(data, split=split, modalities=["rgb", "depth", "normal"], num_frames=cfg["frames"],
                      resize=(cfg["height"], cfg["width"]))
    episodes, wanted = [], set(keys or ())
    for item in ds:
        if wanted and item["key"] not in wanted:
            continue
        for seed in seeds:
            pred = pipe.predict_clip(item, seed=seed, steps=steps, guidance=guidance, where=f"{run} ({ckpt.name})")
            episodes.append(_episode(item, pred, seed))
        if samples is not None and len(episodes) >= samples * len(seeds):
            break
    missing = wanted - {e.extra["clip"] for e in episodes}
    if missing:
        raise InputError(f"{data}: no clip with key(s) {', '.join(sorted(missing))}")
    if not episodes:
        raise InputError(f"{data}: no clips to sample")
    return write_episodes(episodes, out, "sampled", description={
        "model": "tesseract_rgbdn", "run": str(run), "checkpoint": ckpt.name, "data": str(data),
        "seeds": list(seeds)})


def _episode(item: dict, pred: dict, seed: int):
    from dataengine.api import CameraClip, Episode

    T = pred["rgb"].shape[0]
    pose = np.repeat(item["T_world_cam"][:1].numpy().astype(np.float64), T, axis=0)
    depth = pred["depth"].astype(np.float32) if "depth" in pred else None   # an RGB-only run: RGB only
    normal = pred["normal"].astype(np.float32) if "normal" in pred else None
    cam = CameraClip(str(item["camera"]), pred["rgb"], item["K"].numpy().astype(np.float64), pose,
                     depth=depth, depth_kind="relative", normal=normal,
                     valid=None if depth is None else np.ones(depth.shape, bool),
                     provenance={m: {"name": "tesseract_rgbdn"} for m in pred})
    safe = "".join(c if c.isalnum() or c in "-_" else "-" for c in str(item["key"]))
    return Episode(f"{safe}-s{seed}", "sampled", seed, float(item["fps"]) or 8.0, str(item["instruction"]),
                   str(item["embodiment"]), [cam], extra={"clip": str(item["key"]), "seed": seed})


def add_arguments(p: argparse.ArgumentParser) -> None:
    from world_model import arg_bounds as B

    p.add_argument("run", type=Path, help="a training run folder (world-model train)")
    p.add_argument("data", help="dataset folder, manifest or shard")
    p.add_argument("--out", required=True, type=Path, help="output dataset folder (new or empty)")
    p.add_argument("--keys", nargs="+", type=B.text, help="only these clips")
    p.add_argument("--samples", type=B.int_in(1, B.MAX_CLIPS), help="at most N clips")
    p.add_argument("--split", type=B.text, help="only this split (e.g. val)")
    p.add_argument("--seeds", type=B.int_in(0, B.MAX_SEED), nargs="+", default=[0],
                   help=f"one sample per clip and seed (0 to {B.MAX_SEED}, distinct, at most {B.MAX_SEEDS})")
    p.add_argument("--steps", type=B.int_in(1, B.MAX_STEPS), help=f"sampling steps, at most {B.MAX_STEPS} "
                                                                    "(default 50)")
    p.add_argument("--no-guidance", action="store_true")


def run(args) -> int:
    from world_model.arg_bounds import MAX_SEEDS

    if len(args.seeds) > MAX_SEEDS:
        raise InputError(f"--seeds: {len(args.seeds)} seeds, at most {MAX_SEEDS}")
    out = sample_clips(args.run, args.data, args.out, args.keys, args.samples, args.split, args.seeds,
                       args.steps, Guidance(1.0, 1.0) if args.no_guidance else None)
    print(f"wrote {out}")
    return 0
