"""Demonstrations from shards: per episode, the state at its first frame and at every keyframe,
and the action stored at each keyframe, read through `open_dataset` (`keyframes_only=True`, plus
the first frame with `clip_len=1`). One sample per camera: cameras are joined by episode id.

Each state keeps the robot's proprioception at its frame (the samples' `state`), where stored, with
the gripper flag the robot arrived with (`_arrived_gripper` says why), and the hand's measured pose
(the samples' `ee_pose`), where stored.
A training pair i is (state at keyframe i, state at keyframe i+1, instruction, action at keyframe
i). The dataset's action at a frame is the waypoint the expert's segment in force ends at, so the
action at keyframe i is keyframe i+1's commanded pose and gripper (docs/envs.md): executing the
pairs' actions one after another in the environment (`control="keyframe"`) is the keyframe replay
the policies are measured against. Frame 0 is a keyframe in current shards; where it is not, it is
prepended as the first state (its action is likewise the next keyframe's pose).

With `lead_frames=N`, each keyframe state also gets the states of the N clip frames before it that
still belong to its segment (`Demo.leads`: the arm a few millimetres to centimetres short of the
keyframe, read from the whole clips in a third pass): training.pairs_of turns them into the pairs a
policy meets in closed loop, where it arrives near a keyframe but not on it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from dataengine.api import InputError

from .states import State, View


@dataclass
class Demo:
    episode_id: str
    task: str
    instruction: str
    attempt_seed: int | None
    states: list[State]                 # frame 0, then every keyframe
    actions: np.ndarray                 # [len(states) - 1, 7] the action at each state but the last
    frames: list[int] = field(default_factory=list)   # the clip frame of each state
    # per state, the states of up to N frames before it within its segment (nearest first; `lead_frames`)
    leads: list[list[State]] = field(default_factory=list)


def load_demos(data, cameras: list[str], max_demos: int | None = None, lead_frames: int = 0,
               tasks: list[str] | None = None) -> list[Demo]:
    """Every complete episode of `data` (a dataset folder or anything open_dataset takes) that has
    all `cameras`; InputError naming the dataset when none has, or a sample lacks actions.
    `lead_frames`: also read the states up to that many frames before each keyframe (Demo.leads).
    `tasks`: only the episodes of these tasks (the samples' meta `extra.task`); InputError naming
    any task without an episode."""
    from dataengine import open_dataset

    common = dict(modalities=["rgb", "depth"], with_meta=True)
    firsts = {(it["episode_id"], it["camera"]): it for it in open_dataset(data, clip_len=1, **common)
              if it["camera"] in cameras}
    by_episode: dict[str, dict] = {}
    for it in open_dataset(data, keyframes_only=True, **common):
        if it["camera"] in cameras and (tasks is None or _task_of(it) in tasks):
            by_episode.setdefault(it["episode_id"], {})[it["camera"]] = it
    demos = []
    for eid, cams in sorted(by_episode.items()):
        if set(cams) == set(cameras):
            demos.append(_demo(eid, {c: cams[c] for c in cameras}, {c: firsts[(eid, c)] for c in cameras}))
        if max_demos is not None and len(demos) >= max_demos:
            break
    if not demos:
        raise InputError(f"{data}: no episode has keyframes for all of the cameras {cameras}"
                         + (f" among the tasks {tasks}" if tasks is not None else ""))
    lacking = sorted(set(tasks or []) - {d.task for d in demos})
    if lacking and max_demos is None:
        raise InputError(f"{data}: no episode of the task(s) {lacking} (it has {sorted({d.task for d in demos})})")
    if lead_frames > 0:
        _add_leads(data, cameras, demos, lead_frames, common)
    return demos


def _add_leads(data, cameras: list[str], demos: list[Demo], n: int, common: dict) -> None:
    """Fill each demo's `leads` from its whole clips: for state j (a keyframe at clip frame f_j), the
    frames f_j - 1 ... f_j - n that come after the previous state's frame. Each lead state's gripper
    flag is the one in force on the way to keyframe j (the previous action's, as _arrived_gripper)."""
    import torch

    from dataengine import open_dataset

    wanted = {d.episode_id: d for d in demos}
    clips: dict[str, dict] = {}
    for it in open_dataset(data, **common):              # whole clips, one sample at a time
        d = wanted.get(it["episode_id"])
        if d is None or it["camera"] not in cameras:
            continue
        picks = [f for j in range(1, len(d.frames)) for f in _lead_frames(d.frames, j, n)]
        idx = torch.as_tensor(picks, dtype=torch.long)    # fancy indexing copies: the clip is let go
        clips.setdefault(d.episode_id, {})[it["camera"]] = {
            "rgb": it["rgb"][idx], "depth": it["depth"][idx], "K": it["K"],
            "T_world_cam": it["T_world_cam"][idx], **{k: it[k][idx] for k in ("state", "ee_pose") if k in it}}
        if len(clips[d.episode_id]) == len(cameras):
            _fill_leads(d, {c: clips[d.episode_id][c] for c in cameras}, n)
            del clips[d.episode_id]                     # done: the copies go with it
    missing = [d.episode_id for d in demos if not d.leads]
    if missing:
        raise InputError(f"{data}: episode {missing[0]} has keyframes but no whole clip for all of {cameras}")


def _task_of(item: dict) -> str:
    return str(json.loads(item["meta"]).get("extra", {}).get("task", ""))


def _lead_frames(frames: list[int], j: int, n: int) -> list[int]:
    return [f for f in range(frames[j] - 1, frames[j] - n - 1, -1) if f > frames[j - 1]]


def _fill_leads(d: Demo, items: dict, n: int) -> None:
    k, leads = 0, [[]]
    for j in range(1, len(d.frames)):
        row = []
        for _ in _lead_frames(d.frames, j, n):
            s = _state(items, k)
            if s.robot is not None:
                s.robot = s.robot.copy()
                s.robot[-1] = float(d.actions[j - 1][6] > 0.5)
            row.append(s)
            k += 1
        leads.append(row)
    d.leads = leads



def _demo(eid: str, keyed: dict, first: dict) -> Demo:
    ref = next(iter(keyed.values()))
    if "action" not in ref:
        raise InputError(f"{ref['key']}: sample stores no 'action' (a policy needs the robot's actions)")
    meta = json.loads(ref["meta"])
    frames = ref["frame_index"].tolist()
    states = [_state(first, 0)] if frames[0] != 0 else []
    states += [_state(keyed, i) for i in range(len(frames))]
    actions = ref["action"].numpy().astype(np.float32)
    if frames[0] != 0:
        actions = np.concatenate([first[ref["camera"]]["action"].numpy()[:1], actions])
    actions = actions[:-1]         # the last keyframe's action leads nowhere
    if len(actions) == 0:
        raise InputError(f"{ref['key']}: one keyframe only (a policy needs at least two states)")
    _arrived_gripper(states, actions)
    extra = meta.get("extra", {})
    return Demo(eid, str(extra.get("task", "")), str(ref["instruction"]), extra.get("attempt_seed"),
                states, actions, ([0] if frames[0] != 0 else []) + frames)


def _arrived_gripper(states: list[State], actions: np.ndarray) -> None:
    """Set each keyframe state's gripper flag to the one the robot arrived there with (the previous
    action's), in place. A keyframe is the first frame *after* a segment ends, by when the expert
    has already commanded the next segment: at the grasp keyframe the recorded flag says closed while
    the fingers are still open. The environment's observation after `step(action)` is taken at the
    segment's end and reports the action's flag; this makes the demos say the same."""
    for i in range(1, len(states)):
        if states[i].robot is not None:
            states[i].robot = states[i].robot.copy()
            states[i].robot[-1] = float(actions[i - 1][6] > 0.5)


def _state(items: dict, t: int) -> State:
    ref = next(iter(items.values()))
    robot = ref["state"][t].numpy().astype(np.float32) if "state" in ref else None
    hand = ref["ee_pose"][t].numpy().astype(np.float32) if "ee_pose" in ref else None
    return State({c: View(rgb=it["rgb"][t].numpy().transpose(1, 2, 0), depth=it["depth"][t, 0].numpy(),
                          K=it["K"].numpy(), T_world_cam=it["T_world_cam"][t].numpy())
                  for c, it in items.items()}, robot=robot, hand=hand)
