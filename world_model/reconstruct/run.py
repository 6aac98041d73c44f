"""`world-model reconstruct`: 4D reconstruction of RGB-DN clips (add_arguments + run).

    world-model reconstruct DATASET_OR_TAR --out DIR [--keys K ...] [--samples N]
                            [--preset rlbench|rt1_bridge|rt1|bridge] [--rrd OUT.rrd]
                            [--near M --far M] [--no-ply] [--workers N] [--device cpu|cuda]

Reads clips with dataengine.open_dataset (rgb, depth, normal and, where stored, backward or forward
flow, otherwise DIS flow on the RGB, and the trusted-geometry mask `valid`), refines each clip's
depth (normal integration + the temporal consistency and regularisation terms,
docs/reconstruction.md) and writes, per clip, DIR/<key>/depth.npy (float32
[T,H,W] metres, 0 = invalid), DIR/<key>/frame_000000.ply ... (the 4D point cloud, world frame, one
binary PLY per frame) and DIR/summary.json (last: it exists only once the run completed). A run
first removes an earlier run's summary.json and clip folders from DIR. Exit status: 0 done, 2 bad
usage or bad input.
"""

from __future__ import annotations

import argparse
import itertools
import json
import re
import shutil
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dataengine.errors import InputError


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The `world-model reconstruct` options (the CLI adds them to its sub-command)."""
    p.add_argument("source", help="dataset folder, manifest.json or .tar shard")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--keys", nargs="+", help="only these sample keys")
    p.add_argument("--samples", type=int, help="at most N clips")
    p.add_argument("--split", help="only this split (needs a dataset folder or manifest)")
    p.add_argument("--num-frames", type=int, help="N evenly spaced frames of each clip (default: all)")
    p.add_argument("--resize", type=int, nargs=2, metavar=("H", "W"),
                   help="reconstruct at this size (K follows; flow vectors are scaled)")
    p.add_argument("--preset", default="rlbench", help="loss weights: rlbench, rt1_bridge, rt1, bridge")
    p.add_argument("--near", type=float, help="near plane (m) for relative/disparity depth")
    p.add_argument("--far", type=float, help="far plane (m) for relative/disparity depth")
    p.add_argument("--rrd", type=Path, help="also save the 4D point cloud as a rerun .rrd recording")
    p.add_argument("--no-ply", action="store_true", help="skip the per-frame PLY files")
    p.add_argument("--workers", type=int, default=0,
                   help="reconstruct this many clips at once in worker processes (0: in this one)")
    p.add_argument("--device", help="solve on torch tensors on this device (cpu, cuda, cuda:1, ...); "
                                    "default: the NumPy solver")


def _clip_arrays(item: dict, key: str):
    """(rgb [T,H,W,3] uint8, depth [T,H,W], normal [T,H,W,3], K, T_world_cam, flow or None,
    backward flow or None, valid)."""
    missing = [m for m in ("rgb", "depth", "normal", "K", "T_world_cam") if m not in item]
    if missing:
        raise InputError(f"sample {key}: missing {', '.join(missing)} (reconstruction needs rgb, "
                         "depth, normal, K and T_world_cam)")
    to_np = lambda v: v.numpy() if hasattr(v, "numpy") else np.asarray(v)  # noqa: E731
    rgb = to_np(item["rgb"]).transpose(0, 2, 3, 1).astype(np.uint8)
    depth = to_np(item["depth"])[:, 0].astype(np.float64)
    normal = to_np(item["normal"]).transpose(0, 2, 3, 1).astype(np.float64)
    flow = to_np(item["flow"]).transpose(0, 2, 3, 1).astype(np.float32) if "flow" in item else None
    back = (to_np(item["flow_backward"]).transpose(0, 2, 3, 1).astype(np.float32)
            if "flow_backward" in item else None)
    valid = to_np(item["depth_valid"])[:, 0].astype(bool) if "depth_valid" in item else None
    if "valid" in item:   # trusted geometry (e.g. PyBullet normals): untrusted pixels stay out
        trusted = to_np(item["valid"])[:, 0].astype(bool)
        valid = trusted if valid is None else valid & trusted
    return rgb, depth, normal, to_np(item["K"]).astype(np.float64), \
        to_np(item["T_world_cam"]).astype(np.float64), flow, back, valid


def _folder(key: str) -> str:
    return key.replace("/", "_")


def _jobs(ds, args, preset, solver):
    """One reconstruction job (a dict of arrays and options) per selected clip, in dataset order."""
    wanted = set(args.keys) if args.keys else None
    n = 0
    for item in ds:
        key = str(item["key"])
        if wanted is not None and key not in wanted:
            continue
        rgb, depth, normal, K, T_wc, flow, back, valid = _clip_arrays(item, key)
        empty = [t for t in range(normal.shape[0]) if not (np.linalg.norm(normal[t], axis=-1) > 0.5).any()]
        if empty:
            raise InputError(f"sample {key}: frame(s) {empty[:5]} have no valid normal (all zero): "
                             "reconstruction integrates normals")
        kind = str(item.get("depth_kind", "metric"))
        if kind != "metric" and (args.near is None or args.far is None):
            raise InputError(f"sample {key}: depth is {kind!r}; give --near and --far (metres)")
        yield {"key": key, "rgb": rgb, "depth": depth, "normal": normal, "K": K, "T_world_cam": T_wc,
               "flow": flow, "flow_backward": back, "depth_kind": kind, "preset": preset, "near": args.near,
               "far": args.far, "valid": valid, "solver": solver,
               "fps": float(item.get("fps", 10.0))}
        n += 1
        if args.samples is not None and n >= args.samples:
            return


def _flow_used(job: dict) -> str:
    """Which flow the temporal terms used, for summary.json (see temporal.reconstruct_clip)."""
    if job["flow_backward"] is not None:
        return "stored_backward"
    return "stored_forward" if job["flow"] is not None else "dis"


def _solve(job: dict):
    """reconstruct_clip on one job; (result, seconds). Top level: runs in worker processes too."""
    from .temporal import reconstruct_clip

    t0 = time.perf_counter()
    try:
        res = reconstruct_clip(job["rgb"], job["depth"], job["normal"], job["K"], job["T_world_cam"],
                               flow=job["flow"], flow_backward=job["flow_backward"],
                               depth_kind=job["depth_kind"], preset=job["preset"],
                               near=job["near"], far=job["far"], valid=job["valid"], **job["solver"])
    except ValueError as exc:
        raise InputError(f"sample {job['key']}: {exc}") from None
    return res, time.perf_counter() - t0


def _solved(jobs, workers: int):
    """(job, result, seconds) in job order; clips are independent, so with workers > 0 they are
    solved in that many processes, at most 2 x workers clips in flight (bounded memory)."""
    if workers <= 0:
        for job in jobs:
            yield (job, *_solve(job))
        return
    import multiprocessing as mp
    from collections import deque
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(workers, mp_context=mp.get_context("forkserver")) as pool:
        pending: deque = deque()
        for job in jobs:
            pending.append((job, pool.submit(_solve, job)))
            if len(pending) >= 2 * workers:
                job0, fut = pending.popleft()
                yield (job0, *fut.result())
        while pending:
            job0, fut = pending.popleft()
            yield (job0, *fut.result())


def _write_clip(args, job, res, rec) -> None:
    from dataengine.codecs import encode_npy
    from dataengine.shards import atomic_write_bytes

    from .pointcloud import log_rerun, write_clip_ply

    folder = args.out / _folder(job["key"])
    folder.mkdir(parents=True, exist_ok=True)
    # Temporary name, fsync, rename: a killed run never leaves a truncated depth.npy behind.
    atomic_write_bytes(folder / "depth.npy", encode_npy(res.depth.astype(np.float32)))
    if not args.no_ply:
        write_clip_ply(folder, res.points, res.colors)
    if rec is not None:
        log_rerun(res.points, res.colors, entity=f"{job['key']}/world/points", fps=job["fps"], rec=rec)


SUMMARY = "summary.json"
# What _write_clip leaves in a clip folder, temporaries (".<name>.<pid>.tmp") included.
CLIP_FILE = re.compile(r"depth\.npy|frame_\d{6}\.ply|\..+\.\d+\.tmp")


def _clear_previous_run(out: Path) -> None:
    """A run owns its --out folder. The earlier run's summary.json goes first, so that from here
    until this run writes its own (last), the folder cannot look complete; then the earlier
    clips, so that the files on disk end up matching this run's summary only."""
    from dataengine.shards import fsync_dir

    try:
        for path in [out / SUMMARY, *out.glob(f".{SUMMARY}.*.tmp")]:
            path.unlink(missing_ok=True)
        fsync_dir(out)   # the removal is durable before any new clip is
        for folder in sorted(out.iterdir()):
            if _is_clip_folder(folder):
                shutil.rmtree(folder)
    except OSError as exc:
        raise InputError(f"{out}: cannot remove the earlier run's outputs ({exc})") from None


def _is_clip_folder(folder: Path) -> bool:
    """Only folders holding nothing but clip files count: a user's own folder is never removed."""
    if not folder.is_dir() or folder.is_symlink():
        return False
    files = list(folder.iterdir())
    return bool(files) and all(f.is_file() and not f.is_symlink() and CLIP_FILE.fullmatch(f.name)
                               for f in files)


def _torch_solver(device: str) -> dict:
    """Solver options for --device, checked before any clip is read."""
    from dataengine.models.device import resolve_device

    return {"backend": "torch", "device": str(resolve_device(device, f"--device {device}"))}


def _expected_clips(ds, args) -> int | None:
    """How many clips the run will solve, for the progress bar (None when unknown: no manifest)."""
    try:
        total = len(ds)
    except TypeError:
        total = None
    for limit in (len(set(args.keys)) if args.keys else None, args.samples):
        if limit is not None:
            total = limit if total is None else min(total, limit)
    return total


def run(args) -> int:
    from dataengine import open_dataset
    from dataengine.shards import atomic_write_bytes

    from .presets import get_preset

    src = Path(args.source)
    if not str(args.source).startswith(("http://", "https://", "pipe:")) and not src.exists():
        raise InputError(f"{args.source}: no such dataset folder or shard")
    if args.samples is not None and args.samples < 1:
        raise InputError(f"--samples must be at least 1, got {args.samples}")
    if args.workers < 0:
        raise InputError(f"--workers must be 0 or more, got {args.workers}")
    try:
        preset = get_preset(args.preset)
    except ValueError as exc:
        raise InputError(f"--preset: {exc}") from None
    try:
        ds = open_dataset(str(src), split=args.split,
                          modalities=["rgb", "depth", "normal", "flow", "flow_backward", "valid"],
                          with_meta=True, num_frames=args.num_frames,
                          resize=tuple(args.resize) if args.resize else None)
    except Exception as exc:  # unreadable manifest, bad split, bad --num-frames/--resize, no shards, ...
        raise InputError(f"{args.source}: cannot open dataset: {exc}") from None

    solver = {}
    if args.device:
        solver = _torch_solver(args.device)

    # The first clip is read (and its options checked: depth kind, --near/--far, normals) before
    # anything is created: a rejected run leaves no --out behind.
    jobs = _jobs(ds, args, preset, solver)
    try:
        first = next(jobs)
    except StopIteration:
        first = None
    except (OSError, ValueError, KeyError, RuntimeError) as exc:
        raise InputError(f"{args.source}: {exc}") from None
    jobs = itertools.chain([first], jobs) if first is not None else iter(())
    rec = None
    if args.rrd:
        import rerun as rr
        rec = rr.RecordingStream("world_model_reconstruct")
        args.rrd.parent.mkdir(parents=True, exist_ok=True)
        rec.set_sinks(rr.FileSink(str(args.rrd)))
    args.out.mkdir(parents=True, exist_ok=True)
    _clear_previous_run(args.out)
    wanted = set(args.keys) if args.keys else None
    done, summary = [], {}
    bar = tqdm(total=_expected_clips(ds, args), unit="clip", desc="reconstruct", file=sys.stderr,
               dynamic_ncols=True)
    try:
        for job, res, seconds in _solved(jobs, args.workers):
            key = job["key"]
            _write_clip(args, job, res, rec)
            summary[key] = {"frames": int(res.depth.shape[0]), "height": int(res.depth.shape[1]),
                            "width": int(res.depth.shape[2]), "depth_kind": job["depth_kind"],
                            "flow": _flow_used(job),
                            "seconds": seconds,
                            "points_per_frame": [int(len(p)) for p in res.points]}
            done.append(key)
            bar.update(1)
            bar.write(f"{key}: {res.depth.shape[0]} frames, {seconds:.2f} s -> {args.out / _folder(key)}",
                      file=sys.stdout)
    except InputError:
        raise
    except (OSError, ValueError, KeyError, RuntimeError) as exc:  # corrupt shard, bad sample, ...
        raise InputError(f"{args.source}: {exc}") from None
    finally:
        bar.close()
        if rec is not None:
            rec.flush()
            rec.disconnect()
    if wanted is not None and wanted - set(done) and (args.samples is None or len(done) < args.samples):
        raise InputError(f"{args.source}: no sample with key(s) {', '.join(sorted(wanted - set(done)))}")
    if not done:
        raise InputError(f"{args.source}: no samples to reconstruct")
    atomic_write_bytes(args.out / SUMMARY,   # last: its presence means this run completed
                       json.dumps({"preset": args.preset, "clips": summary}, indent=2).encode())
    if args.rrd:
        print(f"saved {args.rrd}")
    return 0


