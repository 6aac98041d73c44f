"""An ensemble: several trained runs of one model (the same data and settings, different training
seeds) acting as one policy. Each action is the average of every member's outputs over its point
draws (ActionCodec.average: the same decoding as one model's draws), so what one training run
happened to get wrong on a borderline state (a gripper bit, a few millimetres) is outvoted by the
others. Built with `world-model policy evaluate --ensemble RUN_A RUN_B ...`; docs/results/policy.md
has the spread from one training seed to the next that it averages out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from dataengine.api import InputError

from .run_folder import LoadedPolicy
from .states import State


@dataclass
class EnsemblePolicy:
    members: list[LoadedPolicy]

    def __post_init__(self):
        first = self.members[0]
        if len(self.members) < 2:
            raise InputError("--ensemble: give at least two runs")
        for p in self.members[1:]:
            if p.name != first.name or p.codec.to_dict() != first.codec.to_dict():
                raise InputError(f"--ensemble: the runs differ in model or action codec ({first.name} and {p.name}): "
                                 "an ensemble is one model trained on the same data with different seeds")
            if _view(p) != _view(first):
                raise InputError(f"--ensemble: the runs differ in cameras or image size ({_view(first)}, {_view(p)})")

    @property
    def name(self) -> str:
        return f"{self.members[0].name}/ensemble-{len(self.members)}"

    @property
    def needs_future(self) -> bool:
        return self.members[0].needs_future

    @property
    def config(self) -> dict:
        first = self.members[0].config
        seeds = sorted({s for p in self.members for s in p.config.get("train_seeds", [])})
        tasks = sorted({t for p in self.members for t in p.config.get("tasks", [])})
        return {"cameras": first["cameras"], "height": first["height"], "width": first["width"], "tasks": tasks,
                "train_seeds": seeds}

    def for_task(self, task: str) -> EnsemblePolicy:
        return EnsemblePolicy([p.for_task(task) for p in self.members])

    @torch.no_grad()
    def act(self, now: State, future: State | None, instruction: str, rng: np.random.Generator) -> np.ndarray:
        outs = []
        for p in self.members:
            k = int(p.model.draws)
            inputs = p.model.inputs([now] * k, [future] * k if future is not None else None, rng, train=False)
            outs.append(p.model(inputs, p.embed([instruction] * k)))
        codec = self.members[0].codec
        return codec.decode(codec.average(torch.cat(outs)), self.members[0].task)[0]


def _view(p: LoadedPolicy) -> tuple:
    return tuple(p.config["cameras"]), p.config["height"], p.config["width"]
