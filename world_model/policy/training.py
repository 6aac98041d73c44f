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


def pairs_of(demos: list[Demo], with_future: bool = True) -> list[Pair]:
    """(state before keyframe i, state at keyframe i, instruction, action at keyframe i) of every demo,
    then the pairs of its lead states (demos.load_demos(lead_frames=N)): a state L a frame or two short
    of keyframe i gives
    - (L, keyframe i, action i-1): finish the segment (the action in force at L), for every model;
    - (L, keyframe i+1, action i): go on from near keyframe i, for models that read the future state
      (`with_future`): what an ID policy meets in closed loop, having arrived near keyframe i, not on it.
      A behaviour-cloning model has no future to tell this pair from the one before, so it skips it."""
    pairs = [Pair(d.states[i], d.states[i + 1], d.instruction, d.actions[i])
             for d in demos for i in range(len(d.actions))]
    for d in demos:
        for i, leads in enumerate(d.leads):
            for lead in leads:
                pairs.append(Pair(lead, d.states[i], d.instruction, d.actions[i - 1], lead=True))
                if with_future and i < len(d.actions):
                    pairs.append(Pair(lead, d.states[i + 1], d.instruction, d.actions[i], lead=True))
    return pairs


@dataclass
class TrainConfig:
    steps: int = 2000
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 1e-4
    seed: int = 0
    log_every: int = 25
    lead_share: float = 0.5     # of each batch drawn from the lead pairs, where there are any


def draw_weights(pairs: list[Pair], lead_share: float) -> np.ndarray | None:
    """Per-pair draw probabilities giving the lead pairs `lead_share` of every batch in all (there
    are two to three times as many of them as keyframe pairs; left uniform, they would crowd out
    the exact keyframe pairs); None (uniform) when there are none."""
    lead = np.array([p.lead for p in pairs])
    if not lead.any() or lead.all():
        return None
    return np.where(lead, lead_share / lead.sum(), (1 - lead_share) / (~lead).sum())


def train_model(model: PolicyModel, pairs: list[Pair], codec: ActionCodec, embed: InstructionEmbedder,
                cfg: TrainConfig, progress: bool = True) -> list[dict]:
    """Train `model` in place; returns the loss history (one entry per `log_every` steps)."""
    rng = np.random.default_rng(cfg.seed)
    if hasattr(model, "set_position_normalisation"):      # models that output world positions (pointnet vote)
        model.set_position_normalisation(codec.mean, codec.spread)
    targets = codec.encode(np.stack([p.action for p in pairs]))
    text = embed([p.instruction for p in pairs])
    weights = draw_weights(pairs, cfg.lead_share)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(1, cfg.steps), eta_min=cfg.lr * 0.05)
    history, start = [], time.perf_counter()
    model.train()
    for step in range(1, cfg.steps + 1):
        idx = rng.choice(len(pairs), min(cfg.batch_size, len(pairs)), replace=len(pairs) < cfg.batch_size, p=weights)
        batch = [pairs[i] for i in idx]
        inputs = model.inputs([p.now for p in batch], [p.future for p in batch], rng, train=True)
        loss, parts = action_loss(model(inputs, text[idx]), targets[idx])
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
