"""One closed-loop episode in a `dataengine/<task>-v0` environment.

- keyframe replay (no policy): the expert's recorded keyframe actions, one after another;
- an inverse dynamics policy: at keyframe i it sees the environment's current state and the
  oracle's state at keyframe i (the future keyframe the world model would predict), and its action
  is executed; one action per oracle keyframe;
- Image-BC: the current state only, for as many actions as the expert needed plus `extra_actions`.

Each action is executed by executor.py; the episode is a success when the task's predicate holds
after any step (the environment terminates there).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .executor import KeyframeExecutor
from .oracle import OracleEpisode
from .run_folder import LoadedPolicy
from .states import state_from_observation


@dataclass
class Rollout:
    success: bool
    actions: int                   # keyframe actions executed
    steps: int                     # environment steps
    frames: list = field(default_factory=list)


def rollout(env, oracle: OracleEpisode, policy: LoadedPolicy | None, rng: np.random.Generator,
            extra_actions: int = 2, keep_frames: bool = False) -> Rollout:
    obs, info = env.reset(seed=oracle.attempt_seed)
    ex = KeyframeExecutor(env, keep_frames=keep_frames)
    cameras = list(policy.config["cameras"]) if policy is not None else []
    first = next(iter(obs["cameras"].values()))["rgb"]
    out = Rollout(bool(info["success"]), 0, 0, [first] if keep_frames else [])
    n = len(oracle.actions) + (extra_actions if policy is not None and not policy.needs_future else 0)
    for i in range(n):
        if out.success:
            break
        if policy is None:
            action = oracle.actions[i]
        else:
            future = oracle.states[i + 1] if policy.needs_future else None
            action = policy.act(state_from_observation(obs, cameras), future, oracle.instruction, rng)
        done = ex.execute(action)
        obs = done.obs
        out.success, out.actions, out.steps = done.success, out.actions + 1, out.steps + done.steps
        out.frames += done.frames
    return out
