"""`world-model policy train|evaluate ...`: the policy verbs as nested sub-commands
(train_cli.py, evaluate_cli.py)."""

from __future__ import annotations

import argparse

from . import evaluate_cli, train_cli


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="policy_command", required=True)
    for name, mod, text in (("train", train_cli, "train a policy on a dataset's keyframes"),
                            ("evaluate", evaluate_cli, "closed-loop success in the Gymnasium environments")):
        q = sub.add_parser(name, help=text, description=mod.__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(q)
        q.set_defaults(policy_run=mod.run)


def run(args) -> int:
    return args.policy_run(args)
