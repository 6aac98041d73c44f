"""Future keyframes from a keyframe world model: the future provider beside the oracle's
(oracle.py), for `world-model policy evaluate RUN --world-model WM_RUN [--replan]`.

`WorldModelPlanner.plan(now, instruction, seed)` conditions the world model on the current
observation of every camera the policy uses (one sample per camera, batched) and the instruction,
samples the keyframe clip through the project's own loading and sampling (diffusion/generate.py
load_run, diffusion/sample.py sample), and turns frames 1..F-1 into states (predicted_states.py).
It sees the current observation and the instruction, nothing of the expert's recording.

A plan has F - 1 future keyframes (F: the run's keyframe clip length), whatever the expert's
count for the scene: the policy takes one action per predicted keyframe (the episode ends early on
success). Where the expert needs fewer keyframes, the model was trained to repeat the last one
(keyframes.py) and the extra actions aim at the reached state; where it needs more than F - 1, the
plan skips keyframes as the training clips did.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from dataengine.api import InputError

from .predicted_states import PredictedView, predicted_states
from .states import State

EMBODIMENT = "franka_panda"       # the PyBullet robot (the prompt the keyframe model was trained with)


@dataclass
class WorldModelPlanner:
    run: Path
    model: torch.nn.Module
    schedule: object
    codec: object
    text: object
    train_cfg: dict
    checkpoint: str
    steps: int | None = None          # sampling steps (None: the schedule's default, 50)
    guidance: object = None           # sample.Guidance (None: the world model objective's default)
    keep_static: bool = True          # predicted_states: the observation where the model predicts no change

    @property
    def modalities(self) -> tuple[str, ...]:
        from world_model.diffusion.runs import run_modalities

        return run_modalities(self.train_cfg)

    @property
    def has_depth(self) -> bool:
        return "depth" in self.modalities

    @property
    def frames(self) -> int:
        return int(self.train_cfg["frames"])

    def describe(self) -> dict:
        return {"run": str(self.run), "checkpoint": self.checkpoint, "modalities": list(self.modalities),
                "frames": self.frames, "steps": self.steps or self.schedule.sample_steps,
                "keep_static": self.keep_static}

    def plan(self, now: State, instruction: str, seed: int) -> list[State]:
        """F - 1 predicted future states of `now`'s cameras (the same seed: the same plan). The last
        plan is kept: several policies acting on one world model's plan of the same scene (the same
        observation, instruction and seed) share one sampling."""
        key = (seed, instruction, *[(c, v.rgb.tobytes(), np.asarray(v.depth).tobytes()) for c, v in now.views.items()])
        if getattr(self, "_last", (None,))[0] != key:
            self._last = (key, self._sample(now, instruction, seed))
        return list(self._last[1])

    @torch.no_grad()
    def _sample(self, now: State, instruction: str, seed: int) -> list[State]:
        from world_model.diffusion import batches
        from world_model.diffusion import modality_images as M
        from world_model.diffusion.first_frame import frame_item
        from world_model.diffusion.sample import sample
        from world_model.common.text import prompt

        size = (int(self.train_cfg["height"]), int(self.train_cfg["width"]))
        items = []
        for cam, view in now.views.items():
            item = frame_item({"rgb": np.ascontiguousarray(view.rgb), "depth": np.asarray(view.depth, np.float32)},
                              size, cam)
            item.update(instruction=instruction, embodiment=EMBODIMENT)
            items.append(item)
        b = batches.make_batch(batches.collate(items, self.modalities), self.codec)
        text = self.text([prompt(instruction, EMBODIMENT)] * len(items))
        z = sample(self.model, self.schedule, b.cond[:, :1], self.frames, text, seed=seed, steps=self.steps,
                   guidance=self.guidance)
        video = batches.decode(self.codec, z)                                   # [B, F, 9, h, w]
        rgb = M.image_to_rgb(video[:, :, :3]).permute(0, 1, 3, 4, 2).numpy()
        rel = M.image_to_relative_depth(video[:, :, 3:6])[:, :, 0].numpy() if self.has_depth else None
        views = {cam: PredictedView(rgb[k], None if rel is None else rel[k]) for k, cam in enumerate(now.views)}
        return predicted_states(views, now, self.keep_static)


def load_planner(run: Path, steps: int | None = None, guidance=None, keep_static: bool = True) -> WorldModelPlanner:
    """A keyframe world-model run (world-model train DATA --keyframes) as a planner; InputError
    naming the run when it was not trained on keyframe clips (its frames would be evenly spaced
    over the episode, not the keyframes an inverse dynamics policy acts on)."""
    from world_model.diffusion.runs import load_run

    model, schedule, codec, text, train_cfg, ckpt = load_run(Path(run))
    if not train_cfg.get("keyframes", False):
        raise InputError(f"{run}: not a keyframe world model ({ckpt / 'config.json'}: train.keyframes is not "
                         "true); train one with `world-model train DATA --keyframes --out WM_RUN`")
    model.requires_grad_(False)
    return WorldModelPlanner(Path(run), model, schedule, codec, text, train_cfg, ckpt.name, steps, guidance,
                             keep_static)
