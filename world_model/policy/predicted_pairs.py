"""Training pairs whose future is the keyframe world model's own prediction
(`world-model policy train DATA --predicted-futures WM_RUN`), so that an inverse dynamics model
learns to act on the futures it meets in a planned row (`policy evaluate --world-model`), not only
on the expert's recorded keyframes (issue 35: "trained on the world model's own predictions for the
training demos").

Per demonstration, the world model plans once from its first frame and instruction, as a planned
row does after reset (planner.py; the seed from the episode id, so the same demos give the same
pairs). A plan of F - 1 predicted keyframes stands for the demo's states `fit_indices(M, F)[1:]`
(keyframes.py: the states a keyframe clip of F frames shows). In closed loop the policy takes one
action per predicted keyframe, from where it stands (about the state the previous one stands for)
to that keyframe. So predicted keyframe j, standing for state b after the previous one's a < b,
gives the pair (state a, predicted state b, the action that ends at state b's pose: action b - 1),
and, as for the expert's keyframes, (lead state short of a, predicted state b, action b - 1) for
the lead states training.pairs_of uses. Where b = a + 1 that is the expert's own pair with the
prediction as its future; where the plan skips keyframes (an episode of more than F states) the
action is the skipped-to keyframe's, as the planned row needs; where it repeats the last state
(fewer than F) no action leads there and the keyframe gives no pair.
"""

from __future__ import annotations

import sys
import time
import zlib

from world_model.diffusion.keyframes import fit_indices

from .demos import Demo
from .states import State
from .training import Pair, _leads_wanted


def plan_seed(episode_id: str) -> int:
    """The sampling seed of a demo's plan: fixed by its episode id (not its position in the list)."""
    return zlib.crc32(episode_id.encode()) & 0x7FFFFFFF


def demo_predicted_pairs(d: Demo, plan: list[State], frames: int, lead_frames: int | None = None,
                         toggle_lead_frames: int | None = None) -> list[Pair]:
    """The pairs of one demo whose futures are `plan` (the F - 1 predicted keyframes, F = `frames`)."""
    if len(plan) != frames - 1:
        raise ValueError(f"a plan of {len(plan)} keyframes for a {frames}-frame keyframe model")
    idx = fit_indices(len(d.states), frames)
    pairs = []
    for j, future in enumerate(plan):
        a, b = int(idx[j]), int(idx[j + 1])
        if b <= a:
            continue                     # the last state repeated: no action leads there
        action = d.actions[b - 1]
        pairs.append(Pair(d.states[a], future, d.instruction, action, predicted=True))
        leads = d.leads[a] if a < len(d.leads) else []
        pairs += [Pair(lead, future, d.instruction, action, lead=True, predicted=True)
                  for lead in leads[:_leads_wanted(d, a, lead_frames, toggle_lead_frames)]]
    return pairs


def predicted_pairs(demos: list[Demo], planner, lead_frames: int | None = None,
                    toggle_lead_frames: int | None = None, progress: bool = True) -> list[Pair]:
    """Every demo's pairs on its own plan (`planner`: planner.WorldModelPlanner), with rate and ETA."""
    pairs, start = [], time.perf_counter()
    for n, d in enumerate(demos, 1):
        first = State(d.states[0].views)          # what a planned row has after reset: the observation
        plan = planner.plan(first, d.instruction, plan_seed(d.episode_id))
        pairs += demo_predicted_pairs(d, plan, planner.frames, lead_frames, toggle_lead_frames)
        if progress:
            rate = n / max(time.perf_counter() - start, 1e-9)
            print(f"\rplanning the demos' futures: {n}/{len(demos)}  {rate:.2f} demos/s  ETA "
                  f"{(len(demos) - n) / rate:.0f} s", end="", file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    return pairs
