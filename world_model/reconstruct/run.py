"""`world-model reconstruct`: 4D reconstruction of RGB-DN clips (add_arguments + run).

    world-model reconstruct DATASET_OR_TAR --out DIR [--keys K ...] [--samples N]
                            [--frames A:B:S | --num-frames N] [--resize H W]
                            [--preset rlbench|rt1_bridge|rt1|bridge] [--rrd OUT.rrd]
                            [--near M] [--far M] [--no-ply] [--workers N] [--device cpu|cuda]

Reads clips with dataengine.open_dataset (rgb, depth, normal and, where stored, backward or forward
flow, otherwise DIS flow on the RGB, and the trusted-geometry mask `valid`), refines each clip's
depth (normal integration + the temporal consistency and regularisation terms,
docs/reconstruction.md) and writes, per clip, DIR/<key>/depth.npy (float32
[T,H,W] metres, 0 = invalid), DIR/<key>/frame_000000.ply ... (the 4D point cloud, world frame, one
binary PLY per frame) and DIR/summary.json (rewritten as each clip finishes; "complete": true once
the run completed: outputs.py). Relative/disparity depth without --near and --far gets its far/near
ratio fitted from the normals (near_far.py). Exit status: 0 done, 2 bad usage or bad input.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dataengine.api import InputError, MAX_FRAMES, MAX_IMAGE_SIDE
from world_model.arg_bounds import MAX_METRES

from .frame_select import frame_indices, parse_frames, select
from .outputs import Summary, check_destinations, clear_previous_run, clip_folder, write_clip

MAX_WORKERS = 64      # worker processes: far above the cores of any machine this runs on


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The `world-model reconstruct` options (the CLI adds them to its sub-command)."""
    p.add_argument("source", help="dataset folder, manifest.json or .tar shard")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--keys", nargs="+", help="only these sample keys")
    p.add_argument("--samples", type=int, help="at most N clips")
    p.add_argument("--split", help="only this split (needs a dataset folder or manifest)")
    p.add_argument("--frames", help="these frames of each clip: START:STOP[:STEP] (stop exclusive, e.g. "
                                    "0:49:2) or a list 0,5,10 (default: all)")
    p.add_argument("--num-frames", type=int, help="N evenly spaced frames of each clip (default: all)")
    p.add_argument("--resize", type=int, nargs=2, metavar=("H", "W"),
                   help="reconstruct at this size (K follows; flow vectors are scaled)")
    p.add_argument("--preset", default="rlbench", help="loss weights: rlbench, rt1_bridge, rt1, bridge")
    p.add_argument("--near", type=float, help="near plane (m) for relative/disparity depth (default: "
                                              "far/near fitted from the normals, near 1 m or from --far)")
    p.add_argument("--far", type=float, help="far plane (m) for relative/disparity depth (see --near)")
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


def _job(item: dict, key: str, args, preset, solver) -> dict:
    """One clip's reconstruction job (arrays and options), its frames selected and checked."""
    rgb, depth, normal, K, T_wc, flow, back, valid = _clip_arrays(item, key)
    try:
        idx = frame_indices(depth.shape[0], args.frames, args.num_frames, f"sample {key}")
    except ValueError as exc:
        raise InputError(str(exc)) from None
    job = select({"key": key, "rgb": rgb, "depth": depth, "normal": normal, "K": K, "T_world_cam": T_wc,
                  "flow": flow, "flow_backward": back, "valid": valid}, idx)
    empty = [int(idx[t]) for t in range(len(idx)) if not (np.linalg.norm(job["normal"][t], axis=-1) > 0.5).any()]
    if empty:
        raise InputError(f"sample {key}: frame(s) {empty[:5]} have no valid normal (all zero): "
                         "reconstruction integrates normals")
    kind = str(item.get("depth_kind", "metric"))
    if kind not in ("metric", "relative", "disparity"):
        raise InputError(f"sample {key}: unknown depth kind {kind!r} (metric, relative or disparity)")
    job.update({"depth_kind": kind, "preset": preset, "near": args.near, "far": args.far, "solver": solver,
                "fps": float(item.get("fps", 10.0)), "frame_indices": [int(i) for i in idx]})
    return job


def _jobs(ds, args, preset, solver):
    """One reconstruction job per selected clip, in dataset order."""
    wanted = set(args.keys) if args.keys else None
    n = 0
    for item in ds:
        key = str(item["key"])
        if wanted is not None and key not in wanted:
            continue
        yield _job(item, key, args, preset, solver)
        n += 1
        if args.samples is not None and n >= args.samples:
            return


def _flow_used(job: dict) -> str:
    """Which flow the temporal terms used, for summary.json (see temporal.reconstruct_clip)."""
    if job["flow_backward"] is not None:
        return "stored_backward"
    return "stored_forward" if job["flow"] is not None else "dis"


def _depth_range(job: dict):
    """near/far for relative/disparity depth: as given, or the ratio fitted from the normals."""
    from .near_far import choose_range

    if job["depth_kind"] == "metric":
        return None
    return choose_range(job["depth"], job["normal"], job["K"], job["depth_kind"], job["near"], job["far"],
                        job["valid"])


def _solve(job: dict, on_frame=None):
    """reconstruct_clip on one job; (result, seconds, depth range or None). Top level: runs in
    worker processes too."""
    from .temporal import reconstruct_clip

    t0 = time.perf_counter()
    try:
        rng = _depth_range(job)
        res = reconstruct_clip(job["rgb"], job["depth"], job["normal"], job["K"], job["T_world_cam"],
                               flow=job["flow"], flow_backward=job["flow_backward"],
                               depth_kind=job["depth_kind"], preset=job["preset"],
                               near=rng.near if rng else None, far=rng.far if rng else None,
                               valid=job["valid"], on_frame=on_frame, **job["solver"])
    except ValueError as exc:
        raise InputError(f"sample {job['key']}: {exc}") from None
    return res, time.perf_counter() - t0, rng


def _solved(jobs, workers: int, frame_bar):
    """(job, result, seconds, depth range) in job order; clips are independent, so with workers > 0
    they are solved in that many processes, at most 2 x workers clips in flight (bounded memory).
    In this process frame_bar follows every frame; with workers it moves a clip at a time."""
    if workers <= 0:
        for job in jobs:
            frame_bar.reset(total=job["depth"].shape[0])
            frame_bar.set_description(f"{job['key']} frames")
            yield (job, *_solve(job, lambda i, sec, its: _frame_done(frame_bar, sec, its)))
        return
    import multiprocessing as mp
    from collections import deque
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(workers, mp_context=mp.get_context("forkserver")) as pool:
        pending: deque = deque()
        for job in jobs:
            pending.append((job, pool.submit(_solve, job)))
            if len(pending) >= 2 * workers:
                yield _collect(*pending.popleft(), frame_bar)
        while pending:
            yield _collect(*pending.popleft(), frame_bar)


def _collect(job, fut, frame_bar):
    res, seconds, rng = fut.result()
    frame_bar.reset(total=res.depth.shape[0])
    frame_bar.update(res.depth.shape[0])
    return job, res, seconds, rng


def _frame_done(bar, seconds: float, iterations: int) -> None:
    bar.set_postfix_str(f"{seconds:.1f} s, {iterations} it", refresh=False)
    bar.update(1)


def _clip_entry(job, res, seconds, rng) -> dict:
    """summary.json's record of one clip."""
    entry = {"frames": int(res.depth.shape[0]), "height": int(res.depth.shape[1]),
             "width": int(res.depth.shape[2]), "frame_indices": job["frame_indices"],
             "depth_kind": job["depth_kind"], "flow": _flow_used(job), "seconds": seconds,
             "seconds_per_frame": [round(float(s), 4) for s in res.seconds_per_frame],
             "iterations_per_frame": [int(i) for i in res.iterations],
             "points_per_frame": [int(len(p)) for p in res.points]}
    if "flow_note" in job:
        entry["flow_note"] = job["flow_note"]
    if rng is not None:
        entry["depth_range"] = rng.as_dict()
    return entry


def _torch_solver(device: str) -> dict:
    """Solver options for --device, checked before any clip is read."""
    from dataengine.api import resolve_device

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


def _check_frame_options(args) -> None:
    """--frames / --num-frames checked before anything is read (per clip: frame_select)."""
    if args.frames is not None and args.num_frames is not None:
        raise InputError("give --frames or --num-frames, not both")
    if args.num_frames is not None and not 1 <= args.num_frames <= MAX_FRAMES:
        raise InputError(f"--num-frames must be from 1 to {MAX_FRAMES}, got {args.num_frames}")
    if args.frames is not None:
        try:
            args.frames = parse_frames(args.frames)
        except ValueError as exc:
            raise InputError(str(exc)) from None


def _prepare(args):
    """(dataset, preset, solver options) after checking every option that needs no clip."""
    from dataengine import open_dataset

    from .presets import get_preset

    src = Path(args.source)
    if not str(args.source).startswith(("http://", "https://", "pipe:")) and not src.exists():
        raise InputError(f"{args.source}: no such dataset folder or shard")
    if args.samples is not None and args.samples < 1:
        raise InputError(f"--samples must be at least 1, got {args.samples}")
    if not 0 <= args.workers <= MAX_WORKERS:
        raise InputError(f"--workers must be from 0 to {MAX_WORKERS}, got {args.workers}")
    if args.resize and not all(1 <= side <= MAX_IMAGE_SIDE for side in args.resize):
        raise InputError(f"--resize sides must be from 1 to {MAX_IMAGE_SIDE}, got {args.resize}")
    _check_frame_options(args)
    _check_depth_range(args)
    try:
        preset = get_preset(args.preset)
    except ValueError as exc:
        raise InputError(f"--preset: {exc}") from None
    try:
        ds = open_dataset(str(src), split=args.split,
                          modalities=["rgb", "depth", "normal", "flow", "flow_backward", "valid"],
                          with_meta=True, resize=tuple(args.resize) if args.resize else None)
    except Exception as exc:  # unreadable manifest, bad split, bad --resize, no shards, ...
        raise InputError(f"{args.source}: cannot open dataset: {exc}") from None
    return ds, preset, _torch_solver(args.device) if args.device else {}


def _check_depth_range(args) -> None:
    for name in ("near", "far"):
        v = getattr(args, name)
        if v is not None and not 0 < v <= MAX_METRES:    # NaN and inf fail too
            raise InputError(f"--{name} must be a positive distance in metres (at most {MAX_METRES:g}), got {v}")
    if args.near is not None and args.far is not None and not args.near < args.far:
        raise InputError(f"--near ({args.near}) must be smaller than --far ({args.far})")


def _recording(args):
    if not args.rrd:
        return None
    import rerun as rr
    rec = rr.RecordingStream("world_model_reconstruct")
    args.rrd.parent.mkdir(parents=True, exist_ok=True)
    rec.set_sinks(rr.FileSink(str(args.rrd)))
    return rec


def _check_keys_found(args, done: list) -> None:
    wanted = set(args.keys) if args.keys else None
    if wanted is not None and wanted - set(done) and (args.samples is None or len(done) < args.samples):
        raise InputError(f"{args.source}: no sample with key(s) {', '.join(sorted(wanted - set(done)))}")
    if not done:
        raise InputError(f"{args.source}: no samples to reconstruct")


def _report(bar, out: Path, key: str, res, seconds: float, rng) -> None:
    fitted = f", near/far {rng.near:.3g}/{rng.far:.3g} m{' (fitted)' if rng.fitted else ''}" if rng else ""
    bar.write(f"{key}: {res.depth.shape[0]} frames, {seconds:.2f} s{fitted} -> {clip_folder(out, key)}",
              file=sys.stdout)


def run(args) -> int:
    check_destinations(args.out, args.source, args.rrd)
    ds, preset, solver = _prepare(args)
    bar = tqdm(total=_expected_clips(ds, args), unit="clip", desc="reconstruct", file=sys.stderr,
               dynamic_ncols=True, position=0)
    frame_bar = tqdm(total=0, unit="frame", file=sys.stderr, dynamic_ncols=True, position=1, leave=False)
    results = _solved(_jobs(ds, args, preset, solver), args.workers, frame_bar)
    rec, done = None, []
    try:
        # The first clip is read, checked and solved before anything is created: a run rejected for
        # its options or its first clip (depth kind, normals, frames, flow) leaves no --out behind.
        first = next(results, None)
        if first is None:
            _check_keys_found(args, done)
        rec = _recording(args)
        args.out.mkdir(parents=True, exist_ok=True)
        clear_previous_run(args.out)
        summary = Summary(args.out, {"preset": args.preset})
        for job, res, seconds, rng in itertools.chain([first], results):
            write_clip(args.out, job["key"], res, args.no_ply, rec, job["fps"])
            summary.add(job["key"], _clip_entry(job, res, seconds, rng))   # after its files: always true
            done.append(job["key"])
            bar.update(1)
            _report(bar, args.out, job["key"], res, seconds, rng)
    except InputError:
        raise
    except (OSError, ValueError, KeyError, RuntimeError) as exc:  # corrupt shard, bad sample, ...
        raise InputError(f"{args.source}: {exc}") from None
    finally:
        frame_bar.close()
        bar.close()
        if rec is not None:
            rec.flush()
            rec.disconnect()
    _check_keys_found(args, done)
    summary.finish()
    if args.rrd:
        print(f"saved {args.rrd}")
    return 0
