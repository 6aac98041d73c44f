"""`world-model` command line: one sub-command per verb, each defined beside its package
(`add_arguments(parser)` and `run(args)`, as `dataengine annotate`). Errors are
dataengine.errors, so the exit status means the same in both CLIs: 0 done, 1 a check found
problems, 2 bad usage or bad input.

    world-model reconstruct DATASET_OR_TAR --out DIR ...   (world_model/reconstruct/run.py)
    world-model train DATA --preset tiny --out RUN --max-steps N [--resume]   (diffusion/train.py)
    world-model train-codec DATA --out DIR --max-steps N      (diffusion/small_vae_train.py)
    world-model generate --image PNG --instruction TEXT --run RUN --out DIR    (diffusion/generate.py)
    world-model sample RUN DATA --out DIR [--keys K ...] [--seeds S ...]     (diffusion/sample_clips.py)
    world-model evaluate RUN DATA --table 2 --json OUT [--report DIR]        (eval/run.py)
    world-model policy train DATA --model pointnet_id --out RUN | policy evaluate RUN ...   (policy/)
"""

from __future__ import annotations

import argparse
import os
import sys

from dataengine.api import DataEngineError

# verb -> (module with add_arguments/run, help); modules are imported only when their verb runs
VERBS = {
    "reconstruct": ("world_model.reconstruct.run",
                    "refine depth and build 4D point clouds from RGB-DN clips"),
    "train": ("world_model.diffusion.train_cli", "train the RGB-DN video diffusion world model on shards"),
    "train-codec": ("world_model.diffusion.small_vae_train", "train a small VAE codec for the CPU presets"),
    "generate": ("world_model.diffusion.generate", "an RGB-DN video from a first frame and an instruction"),
    "sample": ("world_model.diffusion.sample_clips", "predicted futures of dataset clips, as a dataset"),
    "evaluate": ("world_model.eval.run", "the paper's Table 2 on held-out clips, with baselines"),
    "policy": ("world_model.policy.cli", "train and evaluate policies (4D/2D inverse dynamics, Image-BC)"),
}


def make_parser() -> argparse.ArgumentParser:
    import importlib

    ap = argparse.ArgumentParser(prog="world-model", description="TesserAct 4D world-model tools")
    sub = ap.add_subparsers(dest="command", required=True)
    for verb, (module, text) in VERBS.items():
        mod = importlib.import_module(module)
        p = sub.add_parser(verb, help=text, description=mod.__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)
    return ap


def main(argv=None) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    args = make_parser().parse_args(argv)
    try:
        return args.func(args)
    except DataEngineError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
