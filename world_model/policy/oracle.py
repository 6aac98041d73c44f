"""Oracle future keyframes: the expert's own recorded keyframe observations for an evaluation seed.

Until the world model predicts keyframes well, the inverse dynamics policies are fed the states
the scripted expert reached at its keyframes in the same scene (the paper's ceiling). They come
from running the PyBullet source's expert for that seed with the policy's cameras and image size:
the source retries a failed expert attempt with a derived seed, so the environment is reset with
the attempt seed that succeeded (`attempt_seed`), the same scene the recorded keyframes show.
The recorded keyframe actions are kept too: replaying them is the keyframe-replay row. Each state
keeps the expert's measured hand pose (`hand`, for diagnostics: the models read only the present
state's, never a future's); proprioception (`robot`) stays None, as a predicted keyframe has none.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .states import State, View


@dataclass
class OracleEpisode:
    task: str
    seed: int                      # the evaluation seed asked for
    attempt_seed: int              # the scene the expert solved (reset the environment with it)
    instruction: str
    states: list[State]            # frame 0, then every keyframe
    actions: np.ndarray            # [len(states) - 1, 7] the expert's action at each keyframe but the last


def record_expert(task: str, seed: int, cameras: list[str], height: int, width: int,
                  perturb: str | None = None) -> OracleEpisode:
    """Run the expert for `seed` and keep its first frame and keyframes as states (every frame is
    recorded, max_frames=1000, so the keyframes are the expert's own and not a subsample's).
    `perturb`: a randomisation factor beyond its training range (sources/pybullet/perturb.py), the
    same as the evaluation environment's, so both show one scene."""
    from dataengine.api import PyBulletSource

    params = PyBulletSource.Params(tasks=[task], cameras=list(cameras), height=height, width=width,
                                   max_frames=1000, normals="none", segmentation=False,
                                   perturb=perturb)
    src = PyBulletSource(params, name="oracle")
    ep = src.episode(0, seed=seed)
    clips = {c.name: c for c in ep.cameras}
    frames = ([0] if ep.keyframes[0] != 0 else []) + list(ep.keyframes)
    hands = ep.ee_pose if ep.ee_pose is not None else [None] * ep.num_frames
    states = [State({c: View(clips[c].rgb[t], clips[c].depth[t], clips[c].K, clips[c].T_world_cam[t])
                     for c in cameras}, hand=None if hands[t] is None else np.asarray(hands[t], np.float32))
              for t in frames]
    return OracleEpisode(task, int(seed), int(ep.extra["attempt_seed"]), ep.instruction, states,
                         np.asarray(ep.action[frames[:-1]], np.float32))


class WithheldStates(list):
    """An oracle's states where a planned rollout must not look: any read is an error, so a planned
    row can never act on (or count) the expert's keyframes by mistake."""

    def _read(self, *args, **kwargs):
        raise RuntimeError("an oracle state was read in a world-model (planned) rollout; its future keyframes "
                           "must come from the world model alone")

    __getitem__ = __iter__ = __len__ = __contains__ = __reversed__ = _read


def withheld(oracle: OracleEpisode) -> OracleEpisode:
    """The oracle as a planned rollout gets it: the scene seed, instruction and expert's actions'
    count stay; its states are withheld (WithheldStates)."""
    return replace(oracle, states=WithheldStates())
