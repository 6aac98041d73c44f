"""A per-task policy: one trained model per task, in the subfolders of one run folder
(`world-model policy train DATA --per-task --out RUN` writes RUN/<task>/, each an ordinary run
folder trained on its task's episodes alone). It evaluates as one policy: for each task
`for_task(task)` hands over that task's own model, and asking for a task it has no model of is an
InputError naming the run folder. RLBench-style single-task training, beside the shared
multi-task model that `policy train` makes by default (docs/design/policy_training_pairs.md compares the two).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from dataengine.api import InputError, latest_checkpoint

from .run_folder import LoadedPolicy, load_policy
from .text import InstructionEmbedder


@dataclass
class PerTaskPolicy:
    run: Path
    policies: dict[str, LoadedPolicy]          # task -> the model trained on it alone

    @property
    def name(self) -> str:
        return f"{next(iter(self.policies.values())).name}/per-task"

    @property
    def needs_future(self) -> bool:
        return next(iter(self.policies.values())).needs_future

    @property
    def config(self) -> dict:
        """What evaluation needs of a run's config: the common view, every task, every training seed."""
        first = next(iter(self.policies.values())).config
        seeds = sorted({s for p in self.policies.values() for s in p.config.get("train_seeds", [])})
        return {"cameras": first["cameras"], "height": first["height"], "width": first["width"],
                "tasks": sorted(self.policies), "train_seeds": seeds}

    def for_task(self, task: str) -> LoadedPolicy:
        if task not in self.policies:
            raise InputError(f"{self.run}: a per-task run with no model of {task!r} (it has {sorted(self.policies)})")
        return self.policies[task].for_task(task)


def load_run(run: Path, embed: InstructionEmbedder | None = None) -> LoadedPolicy | PerTaskPolicy:
    """RUN as a policy: its newest checkpoint (run_folder.load_policy), or, where RUN holds no
    checkpoint but its subfolders do (`policy train --per-task`), one model per task; InputError
    naming RUN when it holds neither."""
    run = Path(run)
    subruns = sorted(d for d in run.iterdir() if d.is_dir() and latest_checkpoint(d)) if run.is_dir() else []
    if subruns and latest_checkpoint(run) is None:
        embed = embed or InstructionEmbedder()
        return load_per_task(run, [load_policy(d, embed) for d in subruns], subruns)
    return load_policy(run, embed)


def load_per_task(run: Path, loaded: list[LoadedPolicy], subruns: list[Path]) -> PerTaskPolicy:
    """RUN's sub-runs as one policy; InputError naming the folder whose model is not a single
    task's, or when the sub-runs differ in model, cameras or image size."""
    policies: dict[str, LoadedPolicy] = {}
    for p, folder in zip(loaded, subruns):
        tasks = p.config.get("tasks", [])
        if len(tasks) != 1:
            raise InputError(f"{folder}: inside a per-task run, but trained on {len(tasks)} tasks ({tasks}), not one")
        policies[tasks[0]] = p
    kinds = {(p.name, tuple(p.config["cameras"]), p.config["height"], p.config["width"]) for p in policies.values()}
    if len(kinds) > 1:
        raise InputError(f"{run}: its per-task models differ in model, cameras or image size ({sorted(kinds)})")
    return PerTaskPolicy(Path(run), dict(sorted(policies.items())))
