"""Loader throughput: frames/s delivered to a consumer for RGB+depth+normal clips.

Compares `open_dataset` (through a torch DataLoader with 0 and 2 workers, batches of 4 clips)
against reading the same tar members with plain `tarfile` and decoding them with OpenCV/numpy
into the same arrays in the same run (in one process; with 2 workers, a 2-process pool sending the
decoded arrays back), at 128x128 and 256x256. The ratio is the cost of everything the loader adds
(partitioning, tensors, batching, worker transport). Usage:

    python benchmarks/loader.py [--clips 96] [--frames 8] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import DataLoader

from dataengine import open_dataset
from dataengine.build import build
from dataengine.recipe import parse_recipe


def make_dataset(root: Path, res: int, clips: int, frames: int) -> Path:
    recipe = parse_recipe({
        "name": f"bench{res}", "seed": 0,
        "sources": [{"name": "proc", "type": "procedural", "episodes": clips // 2,
                     "params": {"frames": frames, "height": res, "width": res, "cameras": ["front", "left"]}}],
        "shards": {"max_samples": 16, "episodes_per_task": 4}, "executor": {"workers": 2}})
    out = root / f"res{res}"
    build(recipe, out, progress=False)
    return out


def plain_samples(path: str):
    """The baseline: tarfile + OpenCV + numpy decoding a shard's members into the same arrays a
    consumer gets (RGB order uint8, float32 depth in metres, float32 unit normals), with no
    framework: no partitioning, shuffling, frame selection, tensors or batching."""
    key, members = None, {}
    with tarfile.open(path, "r|") as tar:
        for info in tar:
            k, _, suffix = info.name.partition(".")
            if k != key and members:
                yield _plain_decode(members)
                members = {}
            key, members[suffix] = k, tar.extractfile(info).read()
    if members:
        yield _plain_decode(members)


def _plain_decode(m: dict) -> dict:
    meta = json.loads(m["meta.json"])
    imread = lambda b: cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_UNCHANGED)  # noqa: E731
    rgb = cv2.cvtColor(imread(m["rgb.png"]), cv2.COLOR_BGR2RGB)
    q = imread(m["depth.png"]).astype(np.float32)
    depth = np.where(q > 0, meta["depth"]["offset"] + (q - 1) * meta["depth"]["step"], 0).astype(np.float32)
    normal = cv2.cvtColor(imread(m["normal.png"]), cv2.COLOR_BGR2RGB).astype(np.float32) * (2 / 65535) - 1
    return {"rgb": rgb, "depth": depth, "normal": normal, "frames": meta["num_frames"]}


def plain_read(paths: list[str]) -> int:
    return sum(s["frames"] for p in paths for s in plain_samples(p))


def _plain_shard(path: str) -> list[dict]:
    return list(plain_samples(path))


def time_plain(shards: list[str], workers: int, repeats: int) -> float:
    """Best frames/s of `repeats` passes. With workers, a process pool decodes whole shards and
    sends the arrays back to this process (pickled), the plain way to feed one consumer; the pool
    is started and warmed before timing."""
    best = 0.0
    pool = mp.get_context("forkserver").Pool(workers) if workers else None
    try:
        if pool:
            pool.map(_plain_shard, shards[:workers])
        for _ in range(repeats):
            t0 = time.perf_counter()
            if pool:
                frames = sum(s["frames"] for batch in pool.imap_unordered(_plain_shard, shards) for s in batch)
            else:
                frames = plain_read(shards)
            best = max(best, frames / (time.perf_counter() - t0))
    finally:
        if pool:
            pool.close()
    return best


def time_ours(root: Path, workers: int, repeats: int) -> float:
    """Best frames/s over `repeats` epochs after one warm-up epoch (persistent workers), as a
    training loop sees it."""
    ds = open_dataset(root, modalities=["rgb", "depth", "normal"])
    loader = DataLoader(ds, batch_size=4, num_workers=workers, persistent_workers=workers > 0,
                        multiprocessing_context="forkserver" if workers else None)
    best = 0.0
    for epoch in range(repeats + 1):
        ds.set_epoch(epoch)
        t0 = time.perf_counter()
        frames = 0
        for batch in loader:
            frames += batch["rgb"].shape[0] * batch["rgb"].shape[1]
        if epoch:
            best = max(best, frames / (time.perf_counter() - t0))
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, default=96)
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3, help="best of N runs per row")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for res in (128, 256):
            root = make_dataset(Path(tmp), res, args.clips, args.frames)
            shards = sorted(str(p) for p in (root / "shards").glob("*.tar"))
            for workers in (0, 2):
                plain = time_plain(shards, workers, args.repeats)
                ours = time_ours(root, workers, args.repeats)
                rows.append({"resolution": res, "workers": workers, "frames_per_s": round(ours, 1),
                             "baseline": "plain tar", "baseline_frames_per_s": round(plain, 1),
                             "ratio": round(ours / plain, 3)})
    print(f"{'res':>5} {'workers':>7} {'ours fr/s':>10} {'plain tar fr/s':>15} {'ours/plain':>10}")
    for r in rows:
        print(f"{r['resolution']:>5} {r['workers']:>7} {r['frames_per_s']:>10.0f} "
              f"{r['baseline_frames_per_s']:>15.0f} {r['ratio']:>10.2f}")
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "clips": args.clips, "frames": args.frames}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
