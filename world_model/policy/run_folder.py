"""A policy run folder: RUN/config.json (the model config, cameras, image size, action codec, the
training episodes' seeds) and RUN/checkpoints/step-N/ (dataengine/models/checkpoint.py:
model.safetensors, written atomically). `load_policy(RUN)` rebuilds the trained model for acting.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from dataengine.api import InputError, atomic_write_bytes, latest_checkpoint, read_config, save_checkpoint
from world_model.common.run_folder import open_run

from .actions import ActionCodec
from .protocol import PolicyModel
from .run_config import RUN_KIND
from .states import State
from .text import InstructionEmbedder


def save_run(run: Path, step: int, model: torch.nn.Module, config: dict, history: list[dict]) -> Path:
    run = Path(run)
    run.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(run / "config.json", json.dumps(config, indent=1, sort_keys=True).encode())
    return save_checkpoint(run, step, {"model": model.state_dict()}, config, {"step": step, "history": history})


@dataclass
class LoadedPolicy:
    # the model's name as tables show it (base.PolicyConfig.display_name; `/wm-futures` where it was
    # also trained on a world model's predicted futures: predicted_pairs.py)
    name: str
    model: PolicyModel
    codec: ActionCodec
    config: dict
    embed: InstructionEmbedder
    task: str | None = None        # the task acted on, where known (for_task): the codec's yaw range for it

    @property
    def needs_future(self) -> bool:
        return bool(self.model.needs_future)

    def for_task(self, task: str) -> LoadedPolicy:
        """The model that acts on `task`: a shared model acts on every task (per_task.py differs),
        decoding with that task's yaw range (actions.ActionCodec.yaw_ranges)."""
        return replace(self, task=task)

    @torch.no_grad()
    def act(self, now: State, future: State | None, instruction: str, rng: np.random.Generator) -> np.ndarray:
        """The 7-DoF action for one state (and the next keyframe's state, for the ID models). Models
        that draw points (`draws` > 1) act on the mean of that many draws' outputs, so an action does
        not hang on which few points of the gripper one draw happened to pick."""
        k = int(self.model.draws)
        inputs = self.model.inputs([now] * k, [future] * k if future is not None else None, rng, train=False)
        out = self.model(inputs, self.embed([instruction] * k))
        return self.codec.decode(self.codec.average(out), self.task)[0]


def load_policy(run: Path, embed: InstructionEmbedder | None = None) -> LoadedPolicy:
    """The newest checkpoint of RUN as a policy, opened as run_config.RUN_KIND
    (world_model/common/run_folder.py): InputError naming RUN when it holds none (a per-task run
    folder, whose subfolders are runs, is per_task.load_run's), and naming the file and field when
    its config or weights are not what a policy run holds."""
    try:
        opened = open_run(run, RUN_KIND)
    except InputError as exc:          # weights that do not match: maybe a run from before the twin logit
        hint = _pre_twin_hint(Path(run)) if "model.safetensors" in str(exc) else ""
        raise InputError(f"{exc}{hint}") from None
    policy = opened.typed.policy
    model = policy.build()
    model.load_state_dict(opened.tensors["model"])       # names and shapes checked from the header
    model.eval()
    trained = opened.typed.train
    suffix = "/wm-futures" if trained is not None and trained.predicted_futures is not None else ""
    return LoadedPolicy(policy.display_name() + suffix, model, ActionCodec(**opened.config["codec"]), opened.config,
                        embed or InstructionEmbedder())


def _pre_twin_hint(run: Path) -> str:
    """Why a run trained before the half-turn twin logit does not load (its codec lacks the flag)."""
    try:
        codec = read_config(latest_checkpoint(run)).get("codec")
    except (InputError, TypeError):       # no checkpoint or no readable config: the error says so
        return ""
    if not isinstance(codec, dict) or "half_turn_twins" in codec:
        return ""
    return ("; it was trained before the half-turn twin logit (its codec has no 'half_turn_twins': "
            "10 outputs, this version's models 11, world_model/policy/actions.py): train it again")
