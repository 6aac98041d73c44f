"""Planned rollouts (real PyBullet): a future provider that returns the oracle's keyframes
reproduces the oracle rollout exactly, a wrong one fails, a planned rollout reads no oracle state
(its oracle's states poisoned), replanning asks for a plan per action, and the attribution scores a
plan against the oracle's keyframes."""

from __future__ import annotations

import numpy as np
import pytest

from world_model.policy.attribution import plan_errors
from world_model.policy.oracle import withheld
from world_model.policy.rollout import Planned, rollout

TASK, SEED, SIZE = "pick_and_place", 900_000_001, 64


class ExpertLookup:
    """A stand-in inverse dynamics policy that acts exactly as the expert did: shown one of the
    expert's keyframe states (the same object), it returns the expert's action that reached it;
    shown anything else, it holds still. So the rollout's success is the provider's doing alone."""

    needs_future = True
    config = {"cameras": ["front"]}

    def __init__(self, oracle):
        self.states, self.actions = list(oracle.states), oracle.actions

    def act(self, now, future, instruction, rng):
        j = next((j for j, s in enumerate(self.states) if s is future), 0)
        if j:
            return self.actions[j - 1]
        from scipy.spatial.transform import Rotation

        return np.concatenate([now.hand[:3, 3], Rotation.from_matrix(now.hand[:3, :3]).as_rotvec(),
                               [float(now.robot[-1] > 0.5)]]).astype(np.float32)


class FixedPlanner:
    """A provider whose plan is given; it records the seeds it was asked with."""

    def __init__(self, states):
        self.states, self.seeds = list(states), []

    def plan(self, now, instruction, seed):
        assert now.robot is not None and instruction      # what the observation carries
        self.seeds.append(seed)
        return list(self.states)


@pytest.fixture(scope="module")
def scene():
    import gymnasium as gym

    import dataengine.envs  # noqa: F401
    from world_model.policy.oracle import record_expert

    oracle = record_expert(TASK, SEED, ["front"], SIZE, SIZE)
    env = gym.make(f"dataengine/{TASK}-v0", cameras=("front",), height=SIZE, width=SIZE, control="keyframe",
                   max_steps=1000)
    yield oracle, env
    env.close()


def _run(env, oracle, planner=None, replan=False):
    futures = None if planner is None else Planned(planner, seed=7_000, replan=replan)
    shown = oracle if planner is None else withheld(oracle)      # any read of its states raises
    return rollout(env, shown, ExpertLookup(oracle), np.random.default_rng(0), keep_frames=True, futures=futures)


def test_the_oracles_keyframes_as_a_plan_reproduce_the_oracle_rollout_exactly(scene):
    oracle, env = scene
    base = _run(env, oracle)
    assert base.success                        # the expert's own actions solve this scene
    planned = _run(env, oracle, FixedPlanner(oracle.states[1:]))
    assert (planned.success, planned.actions) == (base.success, base.actions)
    assert len(planned.frames) == len(base.frames)
    assert all(np.array_equal(a, b) for a, b in zip(planned.frames, base.frames))
    assert len(planned.plans) == 1             # planned once, after reset (the paper)


def test_withheld_states_cannot_be_read(scene):
    oracle, env = scene
    hidden = withheld(oracle)
    for read in (lambda s: s[1], len, list, lambda s: oracle.states[0] in s):
        with pytest.raises(RuntimeError, match="oracle state was read"):
            read(hidden.states)
    with pytest.raises(RuntimeError, match="oracle state was read"):       # the oracle path on it
        rollout(env, hidden, ExpertLookup(oracle), np.random.default_rng(0))
    assert hidden.attempt_seed == oracle.attempt_seed and len(hidden.actions) == len(oracle.actions)


def test_a_wrong_plan_fails(scene):
    oracle, env = scene
    wrong = _run(env, oracle, FixedPlanner(oracle.states[1:][::-1]))      # the keyframes backwards
    assert not wrong.success and wrong.actions == len(oracle.states) - 1
    still = _run(env, oracle, FixedPlanner([oracle.states[0]] * 3))        # nothing ever moves
    assert not still.success and still.actions == 3                        # one action per planned keyframe


def test_replanning_asks_for_a_plan_after_every_action(scene):
    oracle, env = scene
    planner = FixedPlanner(oracle.states[1:])
    r = _run(env, oracle, planner, replan=True)
    assert planner.seeds == [7_000 + i for i in range(r.actions)] and len(r.plans) == r.actions
    assert not r.success     # every new plan starts at the first keyframe again: the target never advances


def test_attribution_of_the_oracles_own_keyframes_is_zero_and_of_a_still_plan_is_not(scene):
    oracle, _ = scene
    n = len(oracle.states)
    exact = plan_errors(oracle.states[1:], oracle.states, n)
    assert exact["keyframes_compared"] == n - 1 == exact["expert_keyframes"]
    assert exact["chamfer_mm"] == 0 and exact["absrel"] == 0
    assert exact["gripper_mm"] == 0          # shown at 64x64 in some keyframes, and there exactly
    still = plan_errors([oracle.states[0]] * (n - 1), oracle.states, n)
    assert still["chamfer_mm"] > 3 and still["absrel"] > 0 and still["gripper_mm"] > 20
    # a longer clip than the expert's keyframes: compared with the oracle's padded with its last state
    padded = plan_errors(oracle.states[1:] + [oracle.states[-1]] * 2, oracle.states, n + 2)
    assert padded["keyframes_compared"] == n + 1 and padded["chamfer_mm"] == 0
