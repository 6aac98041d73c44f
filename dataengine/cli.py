"""The `dataengine` command. Exit status: 0 success, 1 a check found problems, 2 bad usage or input."""

from __future__ import annotations

import argparse
import json
import sys

from .errors import DataEngineError


def _build(args) -> int:
    from .build import build
    from .recipe import load_recipe

    overrides = {}
    if args.seed is not None:
        overrides["seed"] = args.seed
    recipe = load_recipe(args.recipe, overrides)
    if args.workers is not None or args.executor is not None or args.address is not None:
        ex = recipe.executor.model_copy(update={k: v for k, v in (
            ("workers", args.workers), ("type", args.executor), ("address", args.address)) if v is not None})
        recipe = recipe.model_copy(update={"executor": ex})
    summary = build(recipe, args.out, overwrite=args.overwrite, progress=not args.quiet)
    print(summary.text())
    return 0  # under on_error=skip, failed episodes are counted in the summary and the manifest


def _verify(args) -> int:
    from .verify import verify_dataset

    report = verify_dataset(args.dataset, progress=not args.quiet)
    for problem in report.problems:
        print(f"BAD {problem}")
    print(f"{'OK' if report.ok else 'FAILED'}: {report.shards} shards, {report.samples} samples, "
          f"{len(report.problems)} problems")
    return 0 if report.ok else 1


def _info(args) -> int:
    from .manifest import MANIFEST, check_summary, read_manifest

    store, m = read_manifest(args.dataset)
    check_summary(m, store.join(MANIFEST))
    if args.json:
        print(json.dumps({k: v for k, v in m.items() if k != "shards"}, indent=1))
        return 0
    t = m["totals"]
    print(f"{store.url}\n  recipe {m['recipe']} (hash {m['recipe_hash']}, seed {m['seed']}), "
          f"format {m['format_version']}, built {m['created']}")
    print(f"  {t['samples']} samples, {t['episodes']} episodes, {t['frames']} frames, "
          f"{t['shards']} shards, {t['bytes'] / 1e6:.1f} MB; failed episodes {t['failed_episodes']}")
    print("  splits: " + ", ".join(f"{k} {v}" for k, v in m["splits"].items()))
    print("  modalities: " + ", ".join(f"{k} {v}" for k, v in m["modalities"].items()))
    for kind, d in m["depth"].items():
        q = d.get("quantiles", {})
        num = lambda v: "n/a" if v is None else f"{v:.4g}"  # noqa: E731  (None: no valid pixel)
        print(f"  depth ({kind}): {d['count']} valid px, min {num(d['min'])}, median "
              f"{num(q.get('0.5'))}, max {num(d['max'])}")
    return 0


def _tasks(args) -> int:
    from .sources.pybullet import describe_tasks

    for name, text in describe_tasks():
        print(f"{name:24s} {text}")
    return 0


def _inspect(args) -> int:
    from .inspect import inspect

    inspect(args.dataset, recipe=args.recipe, samples=args.samples, keys=args.keys,
            save=args.save, spawn=args.spawn, serve=args.serve, port=args.port,
            max_points=args.max_points)
    return 0


def _export(args) -> int:
    from .export import export

    print(export(args.dataset, args.to, args.out, episodes=args.episodes, fps=args.fps))
    return 0


def _annotate(args) -> int:
    from .annotate import run_annotate

    return run_annotate(args)


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dataengine", description="Build, check and stream RGB-DN datasets.")
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build (or resume) a recipe into a dataset folder")
    b.add_argument("recipe")
    b.add_argument("--out", help="output folder (default ./data/<recipe name>)")
    b.add_argument("--workers", type=int, help="worker processes (overrides the recipe)")
    b.add_argument("--executor", choices=["local", "ray"], help="executor (overrides the recipe)")
    b.add_argument("--address", help="Ray cluster address (auto, ray://host:port)")
    b.add_argument("--seed", type=int, help="recipe seed override")
    b.add_argument("--overwrite", action="store_true", help="delete the output folder first")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.set_defaults(func=_build)
    v = sub.add_parser("verify", help="re-hash shards, decode and check every sample")
    v.add_argument("dataset")
    v.add_argument("--quiet", action="store_true")
    v.set_defaults(func=_verify)
    i = sub.add_parser("info", help="summarise a built dataset")
    i.add_argument("dataset")
    i.add_argument("--json", action="store_true")
    i.set_defaults(func=_info)
    a = sub.add_parser("annotate", help="build a dataset straight from videos, frame folders and "
                       "MCAP logs (no recipe)")
    from .annotate import add_arguments as _annotate_arguments

    _annotate_arguments(a)
    a.set_defaults(func=_annotate)
    t = sub.add_parser("tasks", help="list the PyBullet tasks")
    t.set_defaults(func=_tasks)
    n = sub.add_parser("inspect", help="log samples (or a recipe's first episode) to rerun")
    n.add_argument("dataset", nargs="?", help="dataset folder, manifest, shard path or URL")
    n.add_argument("--recipe", help="preview this recipe's first episode instead (no shards written)")
    pick = n.add_mutually_exclusive_group()
    pick.add_argument("--samples", type=int, help="the first K samples in stored order (default 4)")
    pick.add_argument("--keys", nargs="+", help="exactly these sample keys")
    n.add_argument("--save", help="write the recording to this .rrd file")
    n.add_argument("--spawn", action="store_true", help="open a local rerun viewer")
    n.add_argument("--serve", action="store_true", help="serve on 127.0.0.1 until Ctrl+C")
    n.add_argument("--port", type=int, default=9876, help="viewer/server port (default 9876)")
    n.add_argument("--max-points", type=int, default=20000, help="points per camera and frame")
    n.set_defaults(func=_inspect)
    x = sub.add_parser("export", help="export a dataset to LeRobot v3 or MCAP")
    x.add_argument("dataset")
    x.add_argument("--to", required=True, choices=["lerobot", "mcap"])
    x.add_argument("out", help="output folder (lerobot) or .mcap file")
    x.add_argument("--episodes", type=int, help="only the first K episodes (default: all)")
    x.add_argument("--fps", type=int, help="lerobot: resample every episode to this frame rate "
                   "(LeRobot has one integer rate per dataset)")
    x.set_defaults(func=_export)
    return p


def main(argv=None) -> int:
    args = make_parser().parse_args(argv)
    try:
        return args.func(args)
    except DataEngineError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted; rerun the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
