"""One way to open a run folder, for every kind of run (world model, policy, 4D Point-E, frame
estimator): RUN/checkpoints/latest names the newest complete step folder (dataengine's checkpoint
layout), whose config.json is untrusted input.

Each kind registers a `RunKind` beside its typed config (diffusion/run_config.py,
policy/run_config.py, pointe/run_config.py, eval/baselines/frame_estimator_config.py): the section
its checkpoints carry, the checker that types and bounds the config, and the tensors the model
that config describes must hold. `open_run(RUN, kind)` then does the same steps in the same order
for every kind, before anything is built:

1. the newest checkpoint (InputError "RUN: not a <kind> run folder" when there is none);
2. config.json read (size- and depth-bounded) and its section present ("CKPT: not a <kind>
   checkpoint", naming the kind it is when it is another registered one);
3. the kind's checker (InputError naming config.json and the field);
4. the safetensors headers compared with the described model's tensors, then the tensors loaded
   and checked finite (InputError naming the file and the tensor).

Building the model from the checked config stays with each kind (runs.py, run_folder.py, ...).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from dataengine.api import InputError, TensorEntry, latest_checkpoint, load_checkpoint, read_config


@dataclass(frozen=True)
class RunKind:
    title: str                                   # what errors call it: "world-model", "policy", ...
    section: str | None                          # the config key every checkpoint of the kind holds
    parse: Callable[[dict, Path], Any]           # (config, config.json path) -> the typed config
    expected: Callable[[Any, Path], dict[str, TensorEntry]]   # typed config -> its model's tensors
    train_hint: str                              # how to make a run of the kind, for the "none" error
    files: tuple[str, ...] = ("model",)          # the safetensors files a loader reads by default


@dataclass
class OpenedRun:
    run: Path
    checkpoint: Path                             # the step folder
    config: dict                                 # config.json as stored
    typed: Any                                   # what the kind's checker made of it
    tensors: dict[str, dict]                     # file name -> state dict, headers and values checked
    state: dict                                  # state.json (step, history, ...)


KINDS: dict[str, RunKind] = {}


def register(kind: RunKind) -> RunKind:
    """Make `kind` known by its title (its section then names it in another kind's errors)."""
    KINDS[kind.title] = kind
    return kind


def open_run(run: Path, kind: RunKind, files: tuple[str, ...] | None = None) -> OpenedRun:
    """The newest checkpoint of RUN, checked as `kind` (this module's docstring, steps 1-4)."""
    run = Path(run)
    ckpt = find_checkpoint(run, kind)
    where = ckpt / "config.json"
    config = read_config(ckpt)
    check_section(ckpt, config, kind)
    typed = kind.parse(config, where)
    entries = kind.expected(typed, where)
    names = files or kind.files
    tensors, _, state = load_checkpoint(ckpt, names, {name: entries for name in names})
    for name in names:
        check_finite(tensors[name], ckpt / f"{name}.safetensors")
    return OpenedRun(run, ckpt, config, typed, tensors, state)


def find_checkpoint(run: Path, kind: RunKind) -> Path:
    """RUN's newest complete checkpoint; InputError naming RUN when it has none."""
    ckpt = latest_checkpoint(run) if Path(run).is_dir() else None
    if ckpt is None:
        raise InputError(f"{run}: not a {kind.title} run folder (no checkpoint: no checkpoints/latest; "
                         f"{kind.train_hint})")
    return ckpt


def check_section(ckpt: Path, config: dict, kind: RunKind) -> None:
    """InputError when the config lacks the kind's section, or carries another kind's."""
    other = [k.title for k in KINDS.values() if k is not kind and k.section and k.section in config]
    if kind.section is not None and kind.section in config:
        return
    if other or kind.section is not None:
        what = f"a {other[0]} checkpoint" if other else f"its config has no {kind.section!r} entry"
        raise InputError(f"{ckpt}: not a {kind.title} checkpoint ({what})")


def check_finite(state: dict, path: Path) -> None:
    """InputError naming the first tensor holding NaN or inf (a diverged training's weights)."""
    import torch

    for name, value in state.items():
        if value.is_floating_point() and not bool(torch.isfinite(value).all()):
            raise InputError(f"{path}: tensor {name} holds NaN or inf values (weights of a diverged training?)")
