"""`world-model policy evaluate RUN [RUN ...] [--ensemble RUN RUN ...] --tasks ... --episodes N --json OUT
[--videos DIR | --rrd DIR]`: closed-loop success per task (95 % Wilson intervals) in the Gymnasium
environments on seeds no training episode used, beside the replay of the expert's keyframe actions,
printed in the paper's Table 4 layout. The inverse dynamics models are fed oracle future keyframes
(evaluate.py). Each `--ensemble` group of runs is one more policy, their outputs averaged (ensemble.py).
`--world-model WM_RUN [WM_RUN ...]` (keyframe world models, `world-model train DATA --keyframes`) adds
the planned rows (`4dwm`, `unipi`): the future keyframes predicted by the world model once after
reset, or after every action with `--replan` (planner.py), never the oracle's."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dataengine.api import InputError, atomic_write_bytes
from world_model.arg_bounds import MAX_STEPS, int_in

from .evaluate import ORACLE_NOTE, EvalConfig, evaluate
from .per_task import load_run
from .table4 import format_table
from .text import InstructionEmbedder


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("runs", nargs="*", type=Path, help="policy run folder(s) (world-model policy train)")
    p.add_argument("--ensemble", nargs="+", type=Path, action="append", default=[], metavar="RUN",
                   help="these runs (one model, different training seeds) as one policy, outputs averaged; "
                        "give the option again for another ensemble")
    p.add_argument("--tasks", nargs="+", default=None, help="tasks (default: those the runs were trained on)")
    p.add_argument("--episodes", type=int, default=10, help="episodes per task")
    p.add_argument("--seed", type=int, default=0, help="picks the evaluation seeds")
    p.add_argument("--json", type=Path, default=None, help="write the results here")
    p.add_argument("--videos", type=Path, default=None, help="an mp4 per rollout in this folder")
    p.add_argument("--rrd", type=Path, default=None, help="a rerun recording per rollout in this folder")
    p.add_argument("--world-model", nargs="+", type=Path, default=[], metavar="WM_RUN",
                   help="keyframe world-model run(s) (world-model train DATA --keyframes): one more row per "
                        "inverse dynamics policy each can drive, its future keyframes predicted, not the oracle's")
    p.add_argument("--replan", action="store_true",
                   help="with --world-model: predict the keyframes again after every action (the paper "
                        "predicts once after reset)")
    p.add_argument("--wm-steps", type=int_in(1, MAX_STEPS), default=None, metavar="N",
                   help="with --world-model: sampling steps (default the run's schedule's, 50)")
    p.add_argument("--wm-no-guidance", action="store_true",
                   help="with --world-model: one pass per sampling step (s_text = s_image = 1)")
    p.add_argument("--wm-whole-frames", action="store_true",
                   help="with --world-model: the predicted frames as they are (resized to the observation), "
                        "not the observation itself where the model predicts no change (predicted_states.py)")
    p.add_argument("--perturb", default=None, metavar="FACTOR",
                   help="every scene has this randomisation factor beyond its training range, the expert's "
                        "(oracle) scene too: camera_jitter, lighting, textures, distractors or object_size "
                        "(docs/envs.md)")
    p.add_argument("--quiet", action="store_true")


def _tasks(args, policies) -> list[str]:
    from dataengine.api import TASKS

    tasks = args.tasks or sorted({t for p in policies for t in p.config.get("tasks", [])})
    unknown = [t for t in tasks if t not in TASKS]
    if unknown or not tasks:
        raise InputError(f"--tasks: unknown {unknown}; known: {', '.join(TASKS)}" if unknown else "--tasks: none")
    return tasks


def _ensemble(members: list):
    from .ensemble import EnsemblePolicy
    from .run_folder import LoadedPolicy

    if not all(isinstance(m, LoadedPolicy) for m in members):
        raise InputError("--ensemble: each run must be one model (not a per-task run folder)")
    return EnsemblePolicy(members)


PLANNED_NOTE = ("future keyframes predicted by the keyframe world model from the current observation "
                "(once after reset, or after every action with --replan), depth mapped to metres on the "
                "observed depth; never the oracle's")


def _planners(args) -> list:
    """The --world-model runs as planners (checked before any episode); --replan/--wm-* need them."""
    if not args.world_model:
        if args.replan or args.wm_steps is not None or args.wm_no_guidance or args.wm_whole_frames:
            raise InputError("--replan, --wm-steps, --wm-no-guidance and --wm-whole-frames go with "
                             "--world-model WM_RUN")
        return []
    from world_model.diffusion.sample import Guidance

    from .planner import load_planner

    guidance = Guidance(1.0, 1.0) if args.wm_no_guidance else None   # None: the world model's objective's
    return [load_planner(r, args.wm_steps, guidance, keep_static=not args.wm_whole_frames) for r in args.world_model]


def _check_outputs(args) -> None:
    """Before the rollouts: --json replaces no dataset's or run's file; --videos and --rrd are
    no dataset or run folder and hold no policy run (world_model/outputs_guard.py)."""
    from world_model.outputs_guard import check_json_output, check_owned_folder

    if args.json is not None:
        check_json_output(args.json, "--json")
    runs = [*args.runs, *(r for group in args.ensemble for r in group), *args.world_model]
    for option, folder in (("--videos", args.videos), ("--rrd", args.rrd)):
        if folder is not None:
            check_owned_folder(folder, option, runs)


def run(args) -> int:
    from world_model.arg_bounds import MAX_EPISODES, MAX_SEED

    if not 1 <= args.episodes <= MAX_EPISODES:
        raise InputError(f"--episodes must be from 1 to {MAX_EPISODES}, got {args.episodes}")
    if not 0 <= args.seed <= MAX_SEED:
        raise InputError(f"--seed must be from 0 to {MAX_SEED}, got {args.seed}")
    check_perturb(args.perturb)
    _check_outputs(args)
    import torch

    torch.set_num_threads(1)          # small models: thread waits on a busy machine cost more than they give
    embed = InstructionEmbedder()
    if not args.runs and not args.ensemble:
        raise InputError("give a policy run folder (or --ensemble RUN RUN ...)")
    policies = [load_run(r, embed) for r in args.runs]
    policies += [_ensemble([load_run(r, embed) for r in group]) for group in args.ensemble]
    tasks = _tasks(args, policies)
    planners = _planners(args)
    res = evaluate(policies, EvalConfig(tasks, args.episodes, args.seed, args.videos, args.rrd,
                                        progress=not args.quiet, replan=args.replan,
                                        perturb=args.perturb), planners)
    print(format_table(res.rows, tasks))
    print(f"({args.episodes} episodes per task; rows marked oracle: {ORACLE_NOTE}"
          + (f"; {', '.join(res.world_models)}: {PLANNED_NOTE}" if res.world_models else "") + ")")
    if args.json is not None:
        doc = {"policies": res.rows, "future_keyframes": ORACLE_NOTE, "episodes": args.episodes,
               "perturb": args.perturb,
               "runs": {**{str(r): p.name for r, p in zip(args.runs, policies)},
                        **{",".join(map(str, g)): p.name for g, p in zip(args.ensemble, policies[len(args.runs):])}},
               "eval_seeds": res.seeds}
        if res.world_models:
            doc.update(planned_keyframes=PLANNED_NOTE, replan=args.replan, world_models=res.world_models,
                       attribution=res.attribution)
        args.json.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(args.json, json.dumps(doc, indent=1).encode())
    return 0


def check_perturb(factor: str | None) -> None:
    """Before any run loads: the factor is one the PyBullet source knows."""
    from dataengine.api import PERTURB_FACTORS

    if factor is not None and factor not in PERTURB_FACTORS:
        raise InputError(f"--perturb: unknown factor {factor!r}; expected one of {', '.join(PERTURB_FACTORS)}")
