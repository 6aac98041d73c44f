"""Policies on the PyBullet tasks, closed loop, in the paper's Table 4 layout (issue 17).

    python benchmarks/policy.py [--tasks ...] [--demos 50] [--episodes 30] [--steps 8000]
        [--per-task-steps 3000] [--ensemble N] [--jobs 2] [--json PATH]
        [--no-world-model | --wm-train-steps 3000 --wm-frames 13 --wm-sample-steps 20 [--replan]
         [--id-on-predictions]]

Builds `--demos` expert demonstration scenes per task with the PyBullet source, each executed
`--executions` times (2: two sources sharing a scene_seed, each its own 5 mm of DART noise
injection, `--expert-noise`; front + overhead cameras, 64x64, every frame kept so keyframes are the
expert's own: docs/pybullet.md), trains the policies (`world-model policy train`: pointnet_id
shared by all tasks, image_id, image_bc and the paper's ID as written, pointnet_id --head global
--no-change --no-proprio; the ID models with `--cross-executions`; with `--models ...
pointnet_id_per_task` also one pointnet_id per task (`--per-task`); with `--ensemble N`, N - 1
more training seeds of pointnet_id), and evaluates them closed loop (`world-model policy evaluate`,
one process per task) on `--episodes` unseen seeds per task, beside the replay of the expert's own
keyframe actions in the same scenes (the executor's ceiling). The inverse dynamics models get
oracle future keyframes (the expert's, not world-model predictions) in the rows marked oracle; the
world-model rows (on unless `--no-world-model`) train two keyframe world models on the same demos
as jobs beside the policies (`world-model train DEMOS --keyframes F`, RGB-DN and the RGB-only twin,
`--wm-preset`, `--wm-train-steps`) and evaluate `4dwm` (RGB-DN keyframes + pointnet_id) and `unipi`
(RGB-only keyframes + image_id) on the same seeds (`policy evaluate --world-model`, sampling with
`--wm-sample-steps`; `--replan`: a new plan after every action; `--id-on-predictions`: each of those
inverse dynamics models also trained on its world model's plans for the demos, rows `.../wm-futures`),
with each episode's attribution
(the plan's error against the oracle's keyframes) kept in the JSON. Prints the table next to the
paper's Table 4 and writes `{"policies": {name: {"tasks": {task: {"success_rate": .., "episodes":
..}}}}, "targets": ..., "paper": ..., "config": ...}`, `targets` saying per task whether each 4D ID
row reached 90 % of the replay.

`--work WORK --resume` goes on where a stopped run stopped: the build resumes, and each training
job and each task's evaluation whose identical command finished there (WORK/*.done), on runs
trained by identical commands, is reused: a world model trained longer (`--wm-train-steps`: it
continues from its checkpoint) trains the models that read its plans and evaluates again.

Sizing on a 2-core machine (docs/results/policy.md): building ~1 s per demo with 2 workers;
training the tiny preset ~10 steps/s (pointnet_id) to 30-60 steps/s (the others), `--jobs 2`
processes at once (one core each); evaluating ~10 episodes per minute per process (the expert, the replay
and four policies each). The defaults (nine tasks, 50 scenes x 2 executions = 900 demos, 4 x 8000
steps, 270 episodes): build 20.3 (while two other trainings shared the cores; 450 demos alone took
7.0) + training 17.1 wall + evaluation 14.4 = 52 minutes, inside the issue's 2 hours (`--ensemble 3`
adds about 2 x 15 CPU minutes of training; `pointnet_id_per_task` about 40 minutes wall). Memory: a
pointnet_id training on the 900 demos peaks at 6.6 GiB (every state's cloud and change features;
the KD-trees are dropped once the features are computed: 12 GB before), so two at once fit in 24 GB. 50
demos, not 30: open drawer, open jar, put knife and sweep each gained 1-2 of 30 episodes. 30
episodes per task, not 10: at 10, one failure more or less moves a task across the 90 % target (the
Wilson interval of 9/10 is 60-98 %).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from dataengine.build import build
from dataengine.recipe import parse_recipe
from dataengine.shards import atomic_write_bytes
from dataengine.sources.pybullet.tasks import TASKS
from world_model.policy.attribution import failure_attribution, format_failure_attribution
from world_model.policy.evaluate import REPLAY as REPLAY_ROW
from world_model.policy.table4 import PAPER_TABLE4, PAPER_TASKS, format_table

# run folder name -> extra `policy train` arguments; pointnet_id_global is the paper's own ID as written
# (the pooled-feature head, no change feature, the gripper bit from the points alone), trained and
# evaluated beside ours as the ablation
MODELS = {"pointnet_id": ["--model", "pointnet_id"],
          "pointnet_id_per_task": ["--model", "pointnet_id", "--per-task"], "image_id": ["--model", "image_id"],
          "image_bc": ["--model", "image_bc"],
          "pointnet_id_global": ["--model", "pointnet_id", "--head", "global", "--no-change", "--no-proprio"]}
DEFAULT_MODELS = [m for m in MODELS if m != "pointnet_id_per_task"]
ID_ROW, ID2D_ROW, BC_ROW = "pointnet_id (oracle keyframes)", "image_id (oracle keyframes)", "image_bc"
WM_ROW, UNIPI_ROW = "4dwm", "unipi"
# --id-on-predictions: the same with the inverse dynamics models trained on the world models' plans
WMF_ROW, UNIPIF_ROW = "4dwm (pointnet_id/wm-futures)", "unipi (image_id/wm-futures)"
IDF_ROW = "pointnet_id/wm-futures (oracle keyframes)"
# keyframe world-model run folder -> (`world-model train` modalities, the policy model it drives)
WORLD_MODELS = {"wm_rgbdn": (["rgb", "depth", "normal"], "pointnet_id"), "wm_rgb": (["rgb"], "image_id")}
PER_TASK_ROW = "pointnet_id/per-task (oracle keyframes)"
SCENE_SEED_BASE = 1000
PAPER_ROW = {ID_ROW: "4DWM (Ours)", PER_TASK_ROW: "4DWM (Ours)", ID2D_ROW: "UniPi*", BC_ROW: "Image-BC",
             WM_ROW: "4DWM (Ours)", UNIPI_ROW: "UniPi*"}


def demo_recipe(tasks: list[str], demos: int, size: int, seed: int, expert_noise: float = 0.0,
                executions: int = 1) -> dict:
    """`demos` scenes per task; with `executions` > 1 each scene is executed that many times (sources
    sharing a scene_seed, each its own noise_seed: docs/pybullet.md) for cross-execution pairs."""
    params = {"tasks": tasks, "cameras": ["front", "overhead"], "height": size, "width": size,
              "max_frames": 1000, "normals": "none", "expert_noise_m": expert_noise}
    sources = [{"name": "panda", "type": "pybullet", "episodes": demos * len(tasks), "params": params}]
    if executions > 1:      # scene seeds far below the evaluation's (world_model/policy/evaluate.py)
        sources = [{**sources[0], "name": f"panda_{k}",
                    "params": {**params, "scene_seed": SCENE_SEED_BASE + 100_000 * seed, "noise_seed": k}}
                   for k in range(1, executions + 1)]
    return {"name": "policy_demos", "seed": seed, "splits": {"train": 1.0}, "sources": sources,
            "shards": {"max_samples": 64, "episodes_per_task": max(1, demos // 2)},
            "executor": {"type": "local", "workers": 2}, "on_error": "stop"}


def main(argv=None) -> int:
    default_tasks = [t for t in PAPER_TASKS if t in TASKS]
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="+", default=default_tasks, help="default: the paper's nine analogues")
    ap.add_argument("--demos", type=int, default=50, help="expert demonstrations per task")
    ap.add_argument("--episodes", type=int, default=30, help="evaluation episodes per task")
    ap.add_argument("--steps", type=int, default=8000, help="training steps per model")
    ap.add_argument("--per-task-steps", type=int, default=3000,
                    help="training steps of each task's own model (pointnet_id_per_task: one model per task)")
    ap.add_argument("--preset", default="tiny", help="tiny (256 points) | cpu (1024) | paper (8192)")
    ap.add_argument("--noise", type=float, default=0.02,
                    help="relative training noise (the paper's 20 %% is meant for predicted keyframes; with oracle "
                         "ones it costs the point model a factor 2 in position error: docs/design/vote_head.md)")
    ap.add_argument("--expert-noise", type=float, default=0.005,
                    help="metres: the demos' DART noise injection (PyBullet param expert_noise_m; 0 = the noiseless "
                         "expert). With 0, the point model's own few-mm errors compound off the demos' states: "
                         "close box 30 %% -> 100 %% with 5 mm (docs/design/policy_training_pairs.md)")
    ap.add_argument("--executions", type=int, default=2,
                    help="executions of each demo scene (its own expert noise each); > 1 trains the inverse dynamics "
                         "models with --cross-executions too (docs/policy.md, 'Training pairs'); 1: one execution per scene")
    ap.add_argument("--lead-frames", type=int, default=2,
                    help="`policy train --lead-frames`: also train on the states 1..N frames short of each keyframe "
                         "(0: keyframe states only; docs/policy.md)")
    ap.add_argument("--models", nargs="+", default=DEFAULT_MODELS, choices=list(MODELS),
                    help="default: all but pointnet_id_per_task (one model per task: 9 x 3000 steps on twice the "
                         "demos with --executions 2 is ~40 min more; docs/design/policy_training_pairs.md)")
    ap.add_argument("--ensemble", type=int, default=0,
                    help="also evaluate pointnet_id as an ensemble of this many training seeds (--seed, --seed + 1, "
                         "...; the row pointnet_id/ensemble-N; 0: none). With --executions 2 a pointnet_id training "
                         "peaks at about 6.6 GiB (two at once fit in 24 GB)")
    ap.add_argument("--jobs", type=int, default=2,
                    help="processes at once, one thread each: models in training, tasks in evaluation")
    ap.add_argument("--size", type=int, default=64, help="image height and width")
    ap.add_argument("--no-world-model", action="store_true",
                    help="skip the world-model rows (4dwm, unipi) and their keyframe world models' training")
    ap.add_argument("--wm-preset", default="tiny", help="`world-model train --preset` of the keyframe world models")
    ap.add_argument("--wm-train-steps", type=int, default=3000, help="training steps per keyframe world model")
    ap.add_argument("--wm-frames", type=int, default=13,
                    help="keyframe clip length (`world-model train --keyframes F`: the first frame + F - 1 "
                         "keyframes, at most 13, the paper's)")
    ap.add_argument("--wm-sample-steps", type=int, default=20,
                    help="sampling steps per plan (`policy evaluate --wm-steps`)")
    ap.add_argument("--replan", action="store_true", help="world-model rows: a new plan after every action")
    ap.add_argument("--id-on-predictions", action="store_true",
                    help="world-model rows: also train each inverse dynamics model a world model drives on that world "
                         "model's own plans for the demos (`policy train --predicted-futures`, after the world models; "
                         "rows '4dwm (pointnet_id/wm-futures)', 'unipi (image_id/wm-futures)')")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--work", type=Path, default=None, help="keep demos and runs here (default: a temp folder)")
    ap.add_argument("--resume", action="store_true",
                    help="with --work: skip each training and each task's evaluation whose identical command already "
                         "finished there (WORK/*.done) on runs trained by identical commands, so a stopped run goes on where "
                         "it stopped")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    from world_model.outputs_guard import exit_on_bad_json_output

    exit_on_bad_json_output(args.json)   # before the work: never replaces a dataset's or run's file
    if not 2 <= args.wm_frames <= 13 or args.wm_train_steps < 1 or args.wm_sample_steps < 1:
        ap.error("--wm-frames must be 2 to 13 and --wm-train-steps, --wm-sample-steps at least 1")
    if args.resume and args.work is None:
        ap.error("--resume goes with --work WORK (the folder a previous run kept)")
    if args.jobs < 1 or args.executions < 1:
        ap.error(f"--jobs and --executions must be >= 1, got {args.jobs} and {args.executions}")
    if args.ensemble and ("pointnet_id" not in args.models or args.ensemble < 2):
        ap.error("--ensemble N needs N >= 2 and pointnet_id among --models (its first member)")
    missing = [t for t in PAPER_TASKS if t not in TASKS]
    if missing:
        print(f"note: no PyBullet analogue of {missing} yet; those columns stay empty")
    with tempfile.TemporaryDirectory(prefix="policy_bench_") as tmp:
        work = args.work or Path(tmp)
        return run(args, work)


def run(args, work: Path) -> int:
    times = {}
    t0 = time.perf_counter()
    data = work / "demos"
    # a kept --work folder resumes (an identical recipe's finished build is reused, not rebuilt)
    recipe = demo_recipe(args.tasks, args.demos, args.size, args.seed, args.expert_noise, args.executions)
    build(parse_recipe(recipe, "policy benchmark"),
          data, overwrite=args.work is None, progress=True)
    times["build_s"] = time.perf_counter() - t0
    groups = evaluation_groups(args, work)
    rc = train_all(args, data, work, times)
    if rc:
        return rc
    t0 = time.perf_counter()
    columns = sorted(args.tasks, key=lambda t: list(PAPER_TASKS).index(t) if t in PAPER_TASKS else len(PAPER_TASKS))
    doc = evaluate_all(args, groups, work, columns)
    if doc is None:
        return 1
    times["evaluate_s"] = time.perf_counter() - t0
    print("\nMeasured here (success %, 95 % Wilson interval) and the paper's Table 4 (RLBench, 100 episodes):")
    paper_rows = {f"paper: {name}": {"tasks": {t: {"success_rate": v / 100} for t, v in row.items()
                                               if t in args.tasks}}
                  for name, row in PAPER_TABLE4.items()}
    print(format_table({**doc["policies"], **paper_rows}, columns))
    print(f"timings: {', '.join(f'{k} {v:.0f}' for k, v in times.items())}")
    targets = check_targets(doc["policies"], columns)
    for line in targets["lines"]:
        print(line)
    failures = failure_attribution(doc["policies"], doc.get("world_models", {}), columns, doc.get("attribution"))
    if failures:
        print("\nWho failed (a planned row's failures beside its own policy on the oracle's keyframes, same seeds):")
        print(format_failure_attribution(failures))
    if args.json is not None:
        out = {"policies": doc["policies"], "targets": targets, "paper": PAPER_TABLE4, "paper_rows": PAPER_ROW,
               "future_keyframes": doc["future_keyframes"], "eval_seeds": doc["eval_seeds"], "seconds": times,
               **{k: doc[k] for k in ("planned_keyframes", "replan", "world_models", "attribution") if k in doc},
               **({"failure_attribution": failures} if failures else {}),
               "config": {k: v for k, v in vars(args).items() if k not in ("json", "work")}}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(args.json, json.dumps(out, indent=1, default=str).encode())
    return 0


def train_jobs(args, work: Path) -> list[tuple[str, list[str]]]:
    """(label, `policy train` command) per training process, the longest first: one per model, the
    per-task model's tasks split over `--jobs` processes (each loads its tasks' demos only), and the
    ensemble's further training seeds of pointnet_id (its first member is pointnet_id itself)."""
    jobs = []
    for model in args.models:
        if "--per-task" not in MODELS[model]:
            jobs.append((args.steps * (1 if model.startswith("pointnet") else 0.25), model,
                         train_command(args, work, model, f"run_{model}")))
            continue
        for k in range(args.jobs):
            chunk = args.tasks[k::args.jobs]
            if chunk:
                jobs.append((args.per_task_steps * len(chunk), f"{model}_{k}",
                             train_command(args, work, model, f"run_{model}", tasks=chunk)))
    for seed in ensemble_seeds(args)[1:]:
        jobs.append((args.steps, f"pointnet_id_seed{seed}",
                     train_command(args, work, "pointnet_id", f"run_pointnet_id_seed{seed}", seed=seed)))
    for name in world_models(args):     # weighted as the longest jobs: a diffusion step costs most
        jobs.append((3 * args.wm_train_steps, name, world_model_command(args, work, name)))
    return [(label, command) for _, label, command in sorted(jobs, key=lambda j: -j[0])]


def world_models(args) -> list[str]:
    """The keyframe world models whose policy is among --models (none with --no-world-model)."""
    return [] if args.no_world_model else [n for n, (_, model) in WORLD_MODELS.items() if model in args.models]


def world_model_command(args, work: Path, name: str) -> list[str]:
    """`world-model train` of one keyframe world model; --resume: a kept --work folder continues it
    (a new folder starts it: there is no checkpoint to resume)."""
    return [sys.executable, "-m", "world_model.cli", "train", str(work / "demos"), "--keyframes", str(args.wm_frames),
            "--modalities", *WORLD_MODELS[name][0], "--preset", args.wm_preset, "--out", str(work / name),
            "--max-steps", str(args.wm_train_steps), "--seed", str(args.seed), "--resume", "--quiet"]


def world_model_arguments(args, work: Path) -> list[str]:
    """`policy evaluate`'s world-model options (none without world models)."""
    names = world_models(args)
    if not names:
        return []
    return ["--world-model", *[str(work / n) for n in names], "--wm-steps", str(args.wm_sample_steps),
            *(["--replan"] if args.replan else [])]


def ensemble_seeds(args) -> list[int]:
    return [args.seed + i for i in range(args.ensemble)] if args.ensemble > 1 else []


def train_command(args, work: Path, model: str, out: str, tasks: list[str] | None = None,
                  seed: int | None = None) -> list[str]:
    steps = args.steps if tasks is None else args.per_task_steps
    return [sys.executable, "-m", "world_model.cli", "policy", "train", str(work / "demos"), *MODELS[model],
            "--out", str(work / out), "--preset", args.preset, "--max-steps", str(steps),
            "--seed", str(args.seed if seed is None else seed), "--noise", str(args.noise),
            "--lead-frames", str(args.lead_frames),
            *(["--cross-executions"] if args.executions > 1 and model != "image_bc" else []),
            "--overwrite", *(["--tasks", *tasks] if tasks else [])]


def evaluate_policies(args, work: Path) -> list[str]:
    """`policy evaluate`'s policy arguments: every model's run, then the ensemble of pointnet_id's seeds."""
    runs = [str(work / f"run_{model}") for model in args.models]
    members = [str(work / ("run_pointnet_id" if s == args.seed else f"run_pointnet_id_seed{s}"))
               for s in ensemble_seeds(args)]
    return runs + (["--ensemble", *members] if members else [])


def evaluation_groups(args, work: Path) -> list[tuple[str, list[str], list[list[str]]]]:
    """(file suffix, policy arguments, the training commands it reads) of each `policy evaluate`
    process per task: the models, then (--id-on-predictions) the models trained on the world models'
    plans in a process of their own, so adding them to a finished --work folder reuses its
    evaluations (the episodes are the same either way: they depend on the task and episode only).
    The training commands make --resume evaluate again after any of its runs was trained anew."""
    trained = [command for _, command in train_jobs(args, work)]
    groups = [("", evaluate_policies(args, work), trained)]
    later = predicted_future_jobs(args, work)
    return groups + ([("_wm_futures", [str(work / out) for _, out, _ in later],
                       trained + [command for _, _, command in later])] if later else [])


def child_env() -> dict:
    """One thread per process (the packages come from the install, as the benchmark's own do)."""
    return {**os.environ, "OMP_NUM_THREADS": "1"}


def run_logged(command: list[str], log: Path) -> int:
    with open(log, "wb") as f:
        return subprocess.run(command, stdout=f, stderr=subprocess.STDOUT, env=child_env()).returncode


def train_all(args, data: Path, work: Path, times: dict) -> int:
    """`policy train` per job, `--jobs` at a time (each a process with one thread: the training is
    deterministic per seed either way); each one's output in WORK/train_LABEL.log."""
    def train(job) -> int:
        label, command, inputs = job
        if args.resume and finished_before(work / f"train_{label}", command, inputs):
            print(f"reused {label} (the same command finished in this --work folder)", flush=True)
            return 0
        t0 = time.perf_counter()
        rc = run_logged(command, work / f"train_{label}.log")
        if rc == 0:
            mark_finished(work / f"train_{label}", command, inputs)
        times[f"train_{label}_s"] = time.perf_counter() - t0
        print(f"trained {label} in {times[f'train_{label}_s'] / 60:.1f} min (rc {rc}; log "
              f"{work / f'train_{label}.log'})", flush=True)
        return rc

    jobs = [(label, command, []) for label, command in train_jobs(args, work)]
    print(f"training {', '.join(j[0] for j in jobs)}, {args.jobs} at a time; logs in {work}/train_*.log", flush=True)
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        codes = list(pool.map(train, jobs))
    # they plan with the world models just trained: a world model trained anew trains them again
    planners = [world_model_command(args, work, name) for name in world_models(args)]
    later = [(label, command, planners) for label, _, command in predicted_future_jobs(args, work)]
    if later and not any(codes):        # they plan with the world models just trained
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            codes += list(pool.map(train, later))
    return next((rc for rc in codes if rc), 0)


def resume_key(command: list[str], inputs: list[list[str]]) -> dict:
    """What --resume compares: the command and the training commands of the runs it reads (the
    interpreter left out of each), so a run trained again with other settings is not taken as the
    one an earlier evaluation used."""
    return {"command": command[1:], "inputs": [c[1:] for c in inputs]}


def mark_finished(stem: Path, command: list[str], inputs: list[list[str]] = ()) -> None:
    """STEM.done: the key of the command that finished."""
    atomic_write_bytes(stem.with_suffix(".done"), json.dumps(resume_key(command, list(inputs))).encode())


def finished_before(stem: Path, command: list[str], inputs: list[list[str]] = ()) -> bool:
    """The same command on runs trained by the same commands finished here before (STEM.done)."""
    done = stem.with_suffix(".done")
    try:
        return json.loads(done.read_text()) == resume_key(command, list(inputs))
    except (OSError, ValueError):
        return False


def predicted_future_jobs(args, work: Path) -> list[tuple[str, str, list[str]]]:
    """With --id-on-predictions: (label, run folder, `policy train` command) of each world model's
    inverse dynamics model trained on its plans for the demos as well (`--predicted-futures`)."""
    if not args.id_on_predictions:
        return []
    jobs = []
    for name in world_models(args):
        model = WORLD_MODELS[name][1]
        out = f"run_{model}_wm_futures"
        jobs.append((f"{model}_wm_futures", out, train_command(args, work, model, out) + [
            "--predicted-futures", str(work / name), "--wm-steps", str(args.wm_sample_steps)]))
    return jobs


def evaluate_all(args, groups: list[tuple[str, list[str], list[list[str]]]], work: Path,
                 tasks: list[str]) -> dict | None:
    """`policy evaluate` of every group of runs, one process per task and group, `--jobs` at a time
    (a task's episodes are the same whichever process runs them: seeds and rollouts depend on the
    task and episode only); their JSONs merged into WORK/evaluate.json. None when one failed (its
    log says why)."""
    start, done = time.perf_counter(), []
    units = [(task, suffix, runs, inputs) for task in tasks for suffix, runs, inputs in groups]

    def one(unit) -> int:
        task, suffix, runs, inputs = unit
        stem = f"evaluate_{task}{suffix}"
        out = work / f"{stem}.json"
        command = [sys.executable, "-m", "world_model.cli", "policy", "evaluate", *runs,
                   *world_model_arguments(args, work), "--tasks", task,
                   "--episodes", str(args.episodes), "--seed", str(args.seed), "--json", str(out),
                   "--videos", str(work / "videos")]
        if args.resume and out.is_file() and finished_before(work / stem, command, inputs):
            rc = 0
        else:
            rc = run_logged(command, work / f"{stem}.log")
            if rc == 0:
                mark_finished(work / stem, command, inputs)
        done.append(stem)
        wall = time.perf_counter() - start
        wins = ("  ".join(f"{row.split(' ')[0]} {e['tasks'][task]['successes']}/{e['tasks'][task]['episodes']}"
                          for row, e in json.loads(out.read_text())["policies"].items()) if rc == 0 else "")
        print(f"[{len(done)}/{len(units)}] {stem} (rc {rc}) {wins}  ETA "
              f"{wall / len(done) * (len(units) - len(done)) / 60:.0f} min", flush=True)
        return rc

    print(f"evaluating {len(tasks)} tasks x {args.episodes} episodes in {len(units)} processes, {args.jobs} at a "
          f"time; logs in {work}/evaluate_*.log", flush=True)
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        if any(list(pool.map(one, units))):
            return None
    return merge_evaluations([json.loads((work / f"evaluate_{t}{suffix}.json").read_text())
                              for t, suffix, _, _ in units], work)


def merge_evaluations(docs: list[dict], work: Path) -> dict:
    merged = {"policies": {}, "future_keyframes": docs[0]["future_keyframes"], "eval_seeds": {},
              "episodes": docs[0]["episodes"]}
    for key in ("planned_keyframes", "replan"):     # the same in every task's document
        if key in docs[0]:
            merged[key] = docs[0][key]
    for d in docs:
        if "world_models" in d:     # each evaluation group's planned rows
            merged.setdefault("world_models", {}).update(d["world_models"])
        for row, entry in d["policies"].items():
            merged["policies"].setdefault(row, {"tasks": {}})["tasks"].update(entry["tasks"])
        merged["eval_seeds"].update(d["eval_seeds"])
        for row, tasks in d.get("attribution", {}).items():
            merged.setdefault("attribution", {}).setdefault(row, {}).update(tasks)
    atomic_write_bytes(work / "evaluate.json", json.dumps(merged, indent=1).encode())
    return merged


def check_targets(rows: dict, tasks: list[str]) -> dict:
    """The issue's targets as they came out: a 4D ID (the shared model, the per-task ones and the
    ensemble, each where measured) at >= 90 % of the keyframe replay's success on each task, and the ordering
    4D ID > 2D ID > Image-BC on average (the shared models: trained alike)."""
    def rate(row, t):
        return rows[row]["tasks"][t]["success_rate"] if row in rows else None

    per_task, lines = {}, []
    id_rows = [ID_ROW, PER_TASK_ROW] + [r for r in rows if r.startswith("pointnet_id/ensemble-")]
    for row in id_rows:
        if row not in rows:
            continue
        met = {t: rate(row, t) >= 0.9 * rate(REPLAY_ROW, t) for t in tasks}
        per_task[row] = {t: {"replay": rate(REPLAY_ROW, t), "id4d": rate(row, t), "met": met[t]} for t in tasks}
        lines.append(f"target {row.split(' ')[0]} >= 90 % of replay: met on {sum(met.values())} of {len(tasks)} tasks"
                     + "".join(f"; not on {t} ({rate(row, t):.2f} vs {rate(REPLAY_ROW, t):.2f})"
                               for t in tasks if not met[t]))
    means = {row: sum(rate(row, t) for t in tasks) / len(tasks)
             for row in (*id_rows, ID2D_ROW, BC_ROW) if row in rows}
    ordered = all(r in means for r in (ID_ROW, ID2D_ROW, BC_ROW)) and means[ID_ROW] > means[ID2D_ROW] > means[BC_ROW]
    lines.append("mean success: " + ", ".join(f"{k} {v:.2f}" for k, v in means.items())
                 + f" -> ordering 4D ID > 2D ID > Image-BC {'holds' if ordered else 'does not hold'}")
    out = {"per_task": per_task, "means": means, "ordering_holds": ordered, "lines": lines}
    planned = planned_targets(rows, tasks, means)
    if planned:
        out["world_model"] = planned
        lines.extend(planned["lines"])
    return out


def planned_targets(rows: dict, tasks: list[str], means: dict) -> dict | None:
    """Issue 35's targets where the world-model rows ran (without --replan: rows named exactly
    4dwm/unipi): 4dwm > unipi > image_bc on the mean, and 4dwm at >= 50 % of its own oracle row's mean;
    with --id-on-predictions the same for the rows whose inverse dynamics was trained on the world
    models' plans, under "wm_futures"."""
    if WM_ROW not in rows:
        return None
    out = pair_targets(rows, tasks, means, WM_ROW, UNIPI_ROW, ID_ROW)
    if WMF_ROW in rows:
        out["wm_futures"] = pair_targets(rows, tasks, means, WMF_ROW, UNIPIF_ROW, IDF_ROW)
        out["lines"] += out["wm_futures"]["lines"]
    return out


def pair_targets(rows: dict, tasks: list[str], means: dict, wm_row: str, unipi_row: str, oracle_row: str) -> dict:
    """The targets of one 4dwm row and its unipi row, 4dwm against `oracle_row` (its own policy on the
    oracle's keyframes)."""
    def mean(r):
        return sum(rows[r]["tasks"][t]["success_rate"] for t in tasks) / len(tasks)

    wm = {r: mean(r) for r in (wm_row, unipi_row) if r in rows}
    ceiling = mean(oracle_row) if oracle_row in rows else 0.0
    ordered = unipi_row in wm and BC_ROW in means and wm[wm_row] > wm[unipi_row] > means[BC_ROW]
    half = ceiling > 0 and wm[wm_row] >= 0.5 * ceiling     # of a ceiling above zero
    lines = ["world-model rows: " + ", ".join(f"{k} {v:.2f}" for k, v in wm.items())
             + f" -> {wm_row} > {unipi_row} > image_bc {'holds' if ordered else 'does not hold'}; {wm_row} >= 50 % of "
             f"{oracle_row} ({ceiling:.2f}): {'met' if half else 'not met'}"]
    return {"means": wm, "oracle": {oracle_row: ceiling}, "ordering_holds": ordered, "half_of_oracle": half,
            "lines": lines}


if __name__ == "__main__":
    sys.exit(main())
