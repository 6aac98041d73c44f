"""`world-model policy train DATA --model pointnet_id|image_bc|image_id --out RUN [--max-steps N]
[--seed S] [--lead-frames N] [--tasks T ...] [--per-task]`: a policy from the keyframes of a dataset's
episodes (demos.py), written as RUN/config.json and a safetensors checkpoint (run_folder.py).
`--predicted-futures WM_RUN` also trains an inverse dynamics model on the futures a keyframe world model
predicts for the demos (predicted_pairs.py; its rows are named `.../wm-futures`). `--tasks` trains on
those tasks' episodes only; `--per-task` trains one model per task instead of one
shared by all, RUN/<task>/ each (per_task.py: `policy evaluate RUN` acts with the task's own model).
Each model's own options (`--points`, `--head`, `--no-proprio`, ...) come from its config class,
and any other field of it is `--set FIELD=VALUE` (config_options.py). The same data, config and
seed give the same weights."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dataengine.api import InputError, seed_everything

from .actions import ActionCodec
from .base import PolicyConfig
from .config_options import add_model_options, model_overrides
from .demos import load_demos
from .protocol import REGISTRY, make_policy, policy_config
from .predicted_pairs import predicted_pairs
from .run_folder import save_run
from .text import InstructionEmbedder
from .training import TrainConfig, cross_pairs, pairs_of, train_model


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", help="dataset folder (or anything open_dataset reads) with keyframes and actions")
    p.add_argument("--model", required=True, choices=sorted(REGISTRY),
                   help="the policy model (protocol.REGISTRY; docs/policy.md, 'Adding a policy model')")
    p.add_argument("--out", required=True, type=Path, help="run folder to create")
    p.add_argument("--preset", default="cpu", help="size preset: tiny | cpu | paper (8192 points)")
    p.add_argument("--max-steps", type=int, default=2000, help="optimizer steps")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cameras", nargs="+", default=["front", "overhead"],
                   help="cameras whose depth makes the point cloud; the image models use the first")
    p.add_argument("--noise", type=float, default=0.2, help="relative Gaussian noise in training (the paper's 20 %%)")
    add_model_options(p)      # each model config's own options (--points, --head, --no-proprio, ...) and --set
    p.add_argument("--no-half-turn-twins", dest="half_turn_twins", action="store_false",
                   help="fit a top-down hand's rotation exactly as the expert turned it, not up to the "
                        "parallel gripper's half turn (actions.py; for ablations)")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--max-demos", type=int, default=None, help="use at most this many episodes")
    p.add_argument("--tasks", nargs="+", default=None, help="train on these tasks' episodes only (default: all)")
    p.add_argument("--per-task", action="store_true",
                   help="one model per task, each on its task's episodes alone, in RUN/<task>/ (--max-steps each); "
                        "the default is one model shared by all tasks")
    p.add_argument("--lead-frames", type=int, default=2,
                   help="also train on the states this many clip frames before each keyframe (the arm still "
                        "short of it), paired with the next keyframe and its action (training.pairs_of; ID models "
                        "only); 0: keyframe states only. Reads the demos' whole clips (build with every frame kept)")
    p.add_argument("--toggle-lead-frames", type=int, default=None,
                   help="lead states before a keyframe whose action grasps or releases (default: --lead-frames): "
                        "the arm further short of a grasp, paired with the fingers' change there")
    p.add_argument("--cross-executions", action="store_true",
                   help="also pair each execution's states with the next keyframes of other executions of the same "
                        "scene (demos built by sources sharing a scene_seed; training.cross_pairs; ID models only)")
    p.add_argument("--predicted-futures", type=Path, default=None, metavar="WM_RUN",
                   help="also train on pairs whose future is this keyframe world model's prediction for each demo "
                        "(planned once from its first frame, as `policy evaluate --world-model` plans; "
                        "predicted_pairs.py); ID models only")
    p.add_argument("--wm-steps", type=int, default=20, metavar="N",
                   help="with --predicted-futures: sampling steps per plan (as `policy evaluate --wm-steps`)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch CPU threads (1: these small models lose far more to thread waits on a busy "
                        "machine than they gain)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run folder's checkpoints")
    p.add_argument("--quiet", action="store_true")


def config_from_args(args) -> PolicyConfig:
    """The model's typed config from --model, --preset, --noise, the first camera and the model's
    own options (config_options.py); a bad field or value is an InputError before anything is read."""
    cfg = {"model": args.model, "preset": args.preset, "noise": args.noise, "camera": args.cameras[0],
           **model_overrides(args, args.model)}
    typed = policy_config(cfg, f"--model {args.model}")
    typed.check_trainable()
    return typed


def _check(args) -> None:
    for name in ("lead_frames", "toggle_lead_frames"):
        if (getattr(args, name) or 0) < 0:
            raise InputError(f"--{name.replace('_', '-')} must be >= 0, got {getattr(args, name)}")
    for name in ("max_steps", "batch_size"):
        if getattr(args, name) < 1:
            raise InputError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}")
    if args.wm_steps < 1:
        raise InputError(f"--wm-steps must be at least 1, got {args.wm_steps}")
    if _holds_run(args.out) and not args.overwrite:
        raise InputError(f"{args.out}: already holds a run (give --overwrite to replace it)")
    if not Path(args.data).exists() and "://" not in str(args.data):
        raise InputError(f"{args.data}: no such dataset")


def _holds_run(out: Path) -> bool:
    return out.is_dir() and any((d / "checkpoints").exists() for d in [out, *out.iterdir()] if d.is_dir())


def run(args) -> int:
    _check(args)
    cfg = config_from_args(args)
    try:
        demos = load_demos(str(args.data), list(args.cameras), args.max_demos,
                           max(args.lead_frames, args.toggle_lead_frames or 0), args.tasks)
    except (ValueError, OSError) as exc:
        raise InputError(f"{args.data}: cannot read demonstrations: {exc}") from None
    import torch

    torch.set_num_threads(max(1, args.threads))
    planner = _planner(args, cfg)
    if not args.per_task:
        train_one(args, cfg, demos, args.out, planner)
        return 0
    tasks = sorted({d.task for d in demos})
    for i, task in enumerate(tasks):
        if not args.quiet:
            print(f"[{i + 1}/{len(tasks)}] {task}")
        train_one(args, cfg, [d for d in demos if d.task == task], args.out / task, planner)
    return 0


def _planner(args, cfg: PolicyConfig):
    """--predicted-futures as a planner (None without it), checked before any training: a keyframe
    world model (planner.load_planner's error otherwise) whose modalities the model can act on."""
    if args.predicted_futures is None:
        return None
    if not make_policy(cfg).needs_future:
        raise InputError(f"--predicted-futures: {args.model} reads no future state (inverse dynamics models only)")
    from .planner import load_planner

    planner = load_planner(args.predicted_futures, args.wm_steps)
    if args.model.startswith("pointnet") and not planner.has_depth:
        raise InputError(f"--predicted-futures {args.predicted_futures}: an RGB-only world model predicts no "
                         f"depth, and {args.model} acts on point clouds")
    return planner


def train_one(args, cfg: PolicyConfig, demos: list, out: Path, planner=None) -> None:
    """One model on `demos`, from `args.seed`, saved as the run folder `out`; with `planner`, also
    on the pairs whose futures it predicts (predicted_pairs.py)."""
    seed_everything(args.seed)
    model = make_policy(cfg)
    pairs = pairs_of(demos, bool(model.needs_future), args.lead_frames, args.toggle_lead_frames)
    if args.cross_executions and model.needs_future:
        pairs += _cross_pairs_or_fail(demos)
    if planner is not None:
        pairs += predicted_pairs(demos, planner, args.lead_frames, args.toggle_lead_frames, not args.quiet)
    codec = ActionCodec.fit(np.concatenate([d.actions for d in demos]),     # each keyframe action once
                             half_turn_twins=args.half_turn_twins, tasks=[d.task for d in demos for _ in d.actions])
    tc = TrainConfig(steps=args.max_steps, batch_size=args.batch_size, lr=args.lr, seed=args.seed)
    if not args.quiet:
        leads, cross = sum(p.lead and not p.predicted for p in pairs), sum(p.cross for p in pairs)
        predicted = sum(p.predicted for p in pairs)
        print(f"{args.model}: {len(demos)} demonstrations, {len(pairs) - leads - cross - predicted} keyframe pairs + "
              f"{leads} lead pairs + {cross} cross-execution pairs + {predicted} predicted-future pairs, "
              f"{sum(p.numel() for p in model.parameters()):,} parameters, {tc.steps} steps")
    history = train_model(model, pairs, codec, InstructionEmbedder(), tc, progress=not args.quiet)
    view = next(iter(demos[0].states[0].views.values()))
    config = {"policy": cfg.stored(), "codec": codec.to_dict(), "cameras": list(args.cameras),
              "height": int(view.rgb.shape[0]), "width": int(view.rgb.shape[1]),
              "tasks": sorted({d.task for d in demos}), "data": str(args.data), "seed": args.seed,
              "train": {"steps": tc.steps, "batch_size": tc.batch_size, "lr": tc.lr, "pairs": len(pairs),
                        "lead_frames": args.lead_frames, "toggle_lead_frames": args.toggle_lead_frames,
                        "cross_executions": bool(args.cross_executions),
                        "episodes": len(demos), **_predicted_section(planner, pairs)},
              "train_seeds": sorted({int(d.attempt_seed) for d in demos if d.attempt_seed is not None})}
    folder = save_run(out, tc.steps, model, config, history)
    if not args.quiet:
        print(f"loss {history[0]['loss']:.4f} -> {history[-1]['loss']:.4f}; checkpoint {folder}")


def _predicted_section(planner, pairs: list) -> dict:
    """The train section's `predicted_futures` (nothing without a planner: configs stay as before)."""
    if planner is None:
        return {}
    return {"predicted_futures": {"world_model": str(planner.run), "checkpoint": planner.checkpoint,
                                  "sample_steps": int(planner.steps or planner.schedule.sample_steps),
                                  "pairs": sum(p.predicted for p in pairs)}}


def _cross_pairs_or_fail(demos: list) -> list:
    pairs = cross_pairs(demos)
    if not pairs:
        raise InputError("--cross-executions: no two demonstrations share a task and scene (attempt_seed); build "
                         "them with sources sharing a scene_seed (docs/pybullet.md)")
    return pairs

