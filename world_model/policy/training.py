"""Training a policy model on demonstration pairs: AdamW on the action loss, minibatches drawn from
a seeded generator (so the same seed gives the same weights), progress with rate and ETA."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np
import torch

from .actions import ActionCodec, action_loss
from .demos import Demo
from .protocol import PolicyModel
from .states import State
from .text import InstructionEmbedder


@dataclass
class Pair:
    now: State
    future: State
    instruction: str
    action: np.ndarray
    lead: bool = False          # from a lead state (demos.Demo.leads), not a keyframe
    cross: bool = False         # the present from another execution of the same scene (cross_pairs)
    predicted: bool = False     # the future is a world model's prediction (predicted_pairs.py)


def pairs_of(demos: list[Demo], with_future: bool = True, lead_frames: int | None = None,
             toggle_lead_frames: int | None = None) -> list[Pair]:
    """(state before keyframe i, state at keyframe i, instruction, action at keyframe i) of every demo,
    then, for models that read the future state (`with_future`), the pairs of its lead states
    (demos.load_demos(lead_frames=N)): a state L a frame or two short of keyframe i gives
    (L, keyframe i+1, action i), "go on from near keyframe i": what an ID policy meets in closed loop,
    having arrived near a keyframe, not on it (at a grasp: the fingers must close although the arm
    still moved). The pair (L, keyframe i, action i-1), "finish the segment", is left out on purpose:
    beside it, the grasp pair's future differs from its own only by the fingers' closing (a pixel at
    64x64), and with it the 4D ID stopped closing the gripper (docs/design/policy_training_pairs.md).
    A behaviour-cloning model has no future state to read, so it gets the keyframe pairs only."""
    pairs = [Pair(d.states[i], d.states[i + 1], d.instruction, d.actions[i])
             for d in demos for i in range(len(d.actions))]
    if with_future:
        pairs += [Pair(lead, d.states[i + 1], d.instruction, d.actions[i], lead=True)
                  for d in demos for i, leads in enumerate(d.leads) if i < len(d.actions)
                  for lead in leads[:_leads_wanted(d, i, lead_frames, toggle_lead_frames)]]
    return pairs


def cross_pairs(demos: list[Demo]) -> list[Pair]:
    """Pairs across executions of one scene (demos of the same task and `attempt_seed`, built by
    sources sharing a `scene_seed`: docs/pybullet.md): (execution A at keyframe i, execution B at
    keyframe i+1, instruction, B's action i) for every ordered A != B whose expert plans match (the
    same number of keyframes and the same gripper sequence). In closed loop the present comes from
    the policy's own execution and the future keyframe from the expert's: the held object sits a
    centimetre or two apart in the two, so a grasp or release no longer looks like the fingers alone
    changing (docs/design/policy_training_pairs.md). Within one execution that never happens."""
    groups: dict[tuple, list[Demo]] = {}
    for d in demos:
        if d.attempt_seed is not None:
            groups.setdefault((d.task, int(d.attempt_seed)), []).append(d)
    pairs = []
    for group in groups.values():
        for a in group:
            for b in group:
                if a is not b and _same_plan(a, b):
                    pairs += [Pair(a.states[i], b.states[i + 1], b.instruction, b.actions[i], cross=True)
                              for i in range(len(b.actions))]
    return pairs


def _same_plan(a: Demo, b: Demo) -> bool:
    return len(a.actions) == len(b.actions) and bool(np.all((a.actions[:, 6] > 0.5) == (b.actions[:, 6] > 0.5)))


def _leads_wanted(d: Demo, i: int, lead_frames: int | None, toggle_lead_frames: int | None) -> int | None:
    """How many of state i's lead states make pairs: `toggle_lead_frames` where action i changes the
    gripper the robot arrived with (a grasp or release in place), else `lead_frames` (None: all)."""
    toggles = i > 0 and (d.actions[i][6] > 0.5) != (d.actions[i - 1][6] > 0.5)
    return toggle_lead_frames if toggles and toggle_lead_frames is not None else lead_frames


@dataclass
class TrainConfig:
    steps: int = 2000
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 1e-4
    seed: int = 0
    log_every: int = 25


def train_model(model: PolicyModel, pairs: list[Pair], codec: ActionCodec, embed: InstructionEmbedder,
                cfg: TrainConfig, progress: bool = True) -> list[dict]:
    """Train `model` in place; returns the loss history (one entry per `log_every` steps)."""
    rng = np.random.default_rng(cfg.seed)
    model.set_position_normalisation(codec.mean, codec.spread)   # the protocol's hooks (base.PolicyModule)
    model.prepare(pairs, progress)
    targets = codec.encode(np.stack([p.action for p in pairs]))
    text = embed([p.instruction for p in pairs])
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(1, cfg.steps), eta_min=cfg.lr * 0.05)
    history, start = [], time.perf_counter()
    model.train()
    for step in range(1, cfg.steps + 1):
        idx = rng.choice(len(pairs), min(cfg.batch_size, len(pairs)), replace=len(pairs) < cfg.batch_size)
        batch = [pairs[i] for i in idx]
        inputs = model.inputs([p.now for p in batch], [p.future for p in batch], rng, train=True)
        loss, parts = action_loss(model(inputs, text[idx]), targets[idx], codec.half_turn_twins)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        if step % cfg.log_every == 0 or step == 1 or step == cfg.steps:
            history.append({"step": step, "loss": loss.item(), **parts})
            if progress:
                _report(step, cfg.steps, loss.item(), time.perf_counter() - start)
    if progress:
        print(file=sys.stderr)
    model.eval()
    return history


def _report(step: int, total: int, loss: float, elapsed: float) -> None:
    rate = step / max(elapsed, 1e-9)
    eta = (total - step) / max(rate, 1e-9)
    print(f"\rstep {step}/{total}  loss {loss:.4f}  {rate:.1f} steps/s  ETA {eta:.0f} s", end="",
          file=sys.stderr, flush=True)
