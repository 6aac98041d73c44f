"""One closed-loop episode in a `dataengine/<task>-v0` environment with `control="keyframe"` (one
`step` drives to a 7-DoF waypoint with the expert's own executor, then changes the gripper):

- keyframe replay (no policy): the expert's recorded keyframe actions, one step each;
- an inverse dynamics policy: at keyframe i it sees the environment's current state and the
  oracle's state at keyframe i+1 (the future keyframe the world model would predict) and its action
  is stepped; one action per oracle keyframe;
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


def rollout(env, oracle: OracleEpisode, policy: LoadedPolicy | None, rng: np.random.Generator,
            extra_actions: int = 2, keep_frames: bool = False) -> Rollout:
    obs, info = env.reset(seed=oracle.attempt_seed)
    cameras = list(policy.config["cameras"]) if policy is not None else []
    out = Rollout(bool(info["success"]), 0)
    n = len(oracle.actions) + (extra_actions if policy is not None and not policy.needs_future else 0)
    for i in range(n):
        if keep_frames:
            out.frames.append(next(iter(obs["cameras"].values()))["rgb"])
        if out.success:
            break
        if policy is None:
            action = oracle.actions[i]
        else:
            future = oracle.states[i + 1] if policy.needs_future else None
            action = policy.act(state_from_observation(obs, cameras), future, oracle.instruction, rng)
        obs, _, terminated, truncated, info = env.step(np.asarray(action, np.float32))
        out.success, out.actions = bool(info["success"]), out.actions + 1
        if terminated or truncated:
            break
    if keep_frames:
        out.frames.append(next(iter(obs["cameras"].values()))["rgb"])
    return out
