"""One closed-loop episode in a `dataengine/<task>-v0` environment with `control="keyframe"` (one
`step` drives to a 7-DoF waypoint with the expert's own executor, then changes the gripper):

- keyframe replay (no policy): the expert's recorded keyframe actions, one step each;
- an inverse dynamics policy: at keyframe i it sees the environment's current state and the
  future provider's state for keyframe i+1 and its action is stepped; one action per planned
  keyframe. The provider is the oracle (its state at keyframe i+1, the default) or a planner
  (planner.py): the plan made once after reset, or made again from every new observation with
  `replan` (its first keyframe the next target; as many actions as the first plan had). A planner's
  rollout reads nothing of the oracle but its scene seed and instruction;
- Image-BC: the current state only, for as many actions as the expert needed plus `extra_actions`.

The episode is a success when the task's predicate holds after any step (the environment
terminates there).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .oracle import OracleEpisode
from .run_folder import LoadedPolicy
from .states import state_from_observation


@dataclass
class Rollout:
    success: bool
    actions: int                   # keyframe actions stepped
    frames: list = field(default_factory=list)   # the first camera's RGB after reset and each step
    plans: list = field(default_factory=list)    # a planner's plans (list[State] each), in order


@dataclass
class Planned:
    """A planner as a rollout's future provider: `planner.plan(now, instruction, seed)`."""
    planner: object
    seed: int
    replan: bool = False


def rollout(env, oracle: OracleEpisode, policy: LoadedPolicy | None, rng: np.random.Generator,
            extra_actions: int = 2, keep_frames: bool = False, futures: Planned | None = None) -> Rollout:
    obs, info = env.reset(seed=oracle.attempt_seed)
    cameras = list(policy.config["cameras"]) if policy is not None else []
    out = Rollout(bool(info["success"]), 0)
    plan = _plan(futures, obs, cameras, oracle.instruction, out, 0) if futures is not None else None
    n = _action_budget(oracle, policy, plan, extra_actions)
    for i in range(n):
        if keep_frames:
            out.frames.append(next(iter(obs["cameras"].values()))["rgb"])
        if out.success:
            break
        if policy is None:
            action = oracle.actions[i]
        else:
            now = state_from_observation(obs, cameras)
            if futures is not None and futures.replan and i > 0:
                plan = [None] * i + _plan(futures, obs, cameras, oracle.instruction, out, i)
            future = (plan[i] if plan is not None else oracle.states[i + 1]) if policy.needs_future else None
            action = policy.act(now, future, oracle.instruction, rng)
        obs, _, terminated, truncated, info = env.step(np.asarray(action, np.float32))
        out.success, out.actions = bool(info["success"]), out.actions + 1
        if terminated or truncated:
            break
    if keep_frames:
        out.frames.append(next(iter(obs["cameras"].values()))["rgb"])
    return out


def _action_budget(oracle: OracleEpisode, policy, plan: list | None, extra_actions: int) -> int:
    """Replay: the expert's actions; an ID policy: one per future keyframe (the plan's, else the
    oracle's); Image-BC: the expert's count plus `extra_actions`."""
    if policy is None:
        return len(oracle.actions)
    if policy.needs_future:
        return len(plan) if plan is not None else len(oracle.actions)
    return len(oracle.actions) + extra_actions


def _plan(futures: Planned, obs: dict, cameras: list[str], instruction: str, out: Rollout, i: int) -> list:
    """A plan from the current observation (seeded per episode and step: reproducible)."""
    plan = list(futures.planner.plan(state_from_observation(obs, cameras), instruction, futures.seed + i))
    if not plan:
        raise ValueError("the planner returned an empty plan")
    out.plans.append(plan)
    return plan
