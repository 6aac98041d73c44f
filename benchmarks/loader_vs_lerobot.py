"""The same episodes through `open_dataset` and through LeRobot's `LeRobotDataset` (same machine, same run).

    python benchmarks/loader_vs_lerobot.py [--episodes 12 --frames 24 --size 128 --json out.json]

Builds a procedural dataset (2 cameras, RGB + metric depth), exports it with `dataengine export
--to lerobot`, then times RGB+depth clips of `--clip` frames, `DataLoader(batch_size=8)`, 0 and
2 workers, in camera-frames per second (one camera's RGB + depth at one time step = one frame):
ours yields one camera clip per item; LeRobot one item per time step with `delta_timestamps`
windows on both cameras' video and depth. LeRobot runs under `--lerobot-python` (default: this
interpreter if it can import lerobot, else $LEROBOT_PYTHON), since it may need its own environment
(docs/interchange.md). Best of 3 timed passes after a warm-up.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

LEROBOT_CHILD = r"""
import json, sys, time
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
root, clip, workers, batches = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
info = json.load(open(root + "/meta/info.json"))
keys = [k for k in info["features"] if k.startswith(("observation.images.", "observation.depth."))]
cams = sum(k.startswith("observation.images.") for k in keys)
window = [i / info["fps"] for i in range(clip)]
ds = LeRobotDataset("local/bench", root=root, delta_timestamps={k: window for k in keys})
loader = torch.utils.data.DataLoader(ds, batch_size=8, shuffle=True, num_workers=workers,
                                     persistent_workers=workers > 0, generator=torch.Generator().manual_seed(0))
def run():
    n, t = 0, time.perf_counter()
    for i, batch in enumerate(loader):
        n += batch["index"].shape[0] * clip * cams
        if i + 1 >= batches:
            break
    return n / (time.perf_counter() - t)
run()
print(json.dumps({"frames_per_s": max(run() for _ in range(3))}))
"""


def build(root: Path, episodes: int, frames: int, size: int) -> Path:
    from dataengine.build import build as build_dataset
    from dataengine.export import export
    from dataengine.recipe import parse_recipe

    recipe = {"name": "bench", "seed": 0, "executor": {"workers": 2},
              "sources": [{"name": "proc", "type": "procedural", "episodes": episodes,
                           "params": {"frames": frames, "height": size, "width": size,
                                      "cameras": ["front", "left"]}}],
              "shards": {"max_samples": 16, "episodes_per_task": 4}}
    build_dataset(parse_recipe(recipe), root / "ours", progress=False)
    # RGB + depth only: the frame table then holds what both loaders are timed on.
    export(root / "ours", "lerobot", root / "lerobot", modalities=["rgb", "depth"])
    return root


def time_ours(root: Path, clip: int, workers: int) -> float:
    import torch

    from dataengine import open_dataset

    ds = open_dataset(root / "ours", modalities=["rgb", "depth"], clip_len=clip,
                      clip_start="random", shuffle=True)
    loader = torch.utils.data.DataLoader(ds, batch_size=8, num_workers=workers,
                                         persistent_workers=workers > 0)

    def epoch(e: int) -> float:
        ds.set_epoch(e)
        n, t = 0, time.perf_counter()
        for batch in loader:
            n += batch["rgb"].shape[0] * batch["rgb"].shape[1]
        return n / (time.perf_counter() - t)

    epoch(0)
    return max(epoch(e) for e in (1, 2, 3))


def time_lerobot(python: str, root: Path, clip: int, workers: int, batches: int) -> float:
    proc = subprocess.run([python, "-c", LEROBOT_CHILD, str(root / "lerobot"), str(clip),
                           str(workers), str(batches)], capture_output=True, text=True,
                          env={**os.environ, "HF_HUB_OFFLINE": "1"}, timeout=1800)
    if proc.returncode:
        raise RuntimeError(f"LeRobot run failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])["frames_per_s"]


def lerobot_python(arg: str | None) -> str | None:
    if arg:
        return arg
    import importlib.util

    return sys.executable if importlib.util.find_spec("lerobot") else os.environ.get("LEROBOT_PYTHON")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=12)
    p.add_argument("--frames", type=int, default=24)
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--clip", type=int, default=8)
    p.add_argument("--workers", type=int, nargs="+", default=[0, 2])
    p.add_argument("--lerobot-python")
    p.add_argument("--json")
    args = p.parse_args(argv)
    python = lerobot_python(args.lerobot_python)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        root = build(Path(tmp), args.episodes, args.frames, args.size)
        # LeRobot sees every time step; time as many batches as ours reads in an epoch.
        batches = max(4, args.episodes * 2 // 8)
        for w in args.workers:
            ours = time_ours(root, args.clip, w)
            theirs = time_lerobot(python, root, args.clip, w, batches) if python else None
            rows.append({"resolution": args.size, "clip": args.clip, "workers": w,
                         "frames_per_s": round(ours, 1), "baseline": "LeRobotDataset 0.4.x",
                         "baseline_frames_per_s": None if theirs is None else round(theirs, 1),
                         "speedup": None if theirs is None else round(ours / theirs, 2)})
            print(rows[-1], flush=True)
    print("| resolution | clip | workers | ours frames/s | LeRobot frames/s | speed-up |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['resolution']} | {r['clip']} | {r['workers']} | {r['frames_per_s']} | "
              f"{r['baseline_frames_per_s'] or 'n/a'} | {r['speedup'] or 'n/a'} |")
    if python is None:
        print("LeRobot not importable and no --lerobot-python / $LEROBOT_PYTHON: baseline skipped")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
