"""Lead states (demos.load_demos(lead_frames=N), training.pairs_of): the clip frames just short of
each keyframe, read from the whole clips, and the pairs they give."""

from __future__ import annotations

import numpy as np
import pytest

from dataengine import open_dataset
from world_model.policy.demos import load_demos
from world_model.policy.training import pairs_of


@pytest.fixture(scope="module")
def clips(pick_demos):
    """episode id -> the front camera's whole clip (depth [T, H, W], state [T, D])."""
    return {it["episode_id"]: {"depth": it["depth"][:, 0].numpy(), "state": it["state"].numpy()}
            for it in open_dataset(pick_demos, modalities=["depth"], with_meta=True)}


def test_lead_states_are_the_frames_just_before_each_keyframe(pick_demos, clips):
    plain, led = load_demos(pick_demos, ["front"]), load_demos(pick_demos, ["front"], lead_frames=2)
    assert all(d.leads == [] for d in plain)
    some = 0
    for d in led:
        clip = clips[d.episode_id]
        assert len(d.leads) == len(d.states) and d.leads[0] == []
        for j in range(1, len(d.states)):
            expected = [f for f in (d.frames[j] - 1, d.frames[j] - 2) if f > d.frames[j - 1]]
            assert len(d.leads[j]) == len(expected)
            for lead, f in zip(d.leads[j], expected):
                np.testing.assert_array_equal(lead.views["front"].depth, clip["depth"][f])
                np.testing.assert_array_equal(lead.robot[:-1], clip["state"][f][:-1])
                # the flag in force on the way to keyframe j: the previous action's
                assert lead.robot[-1] == float(d.actions[j - 1][6] > 0.5)
                some += 1
    assert some >= 10


def test_lead_pairs_go_on_to_the_next_keyframe(pick_demos):
    d = load_demos(pick_demos, ["front"], lead_frames=1)
    keyed = sum(len(x.actions) for x in d)
    leads = [(x, j, lead) for x in d for j, row in enumerate(x.leads) if j < len(x.actions) for lead in row]
    with_future, without = pairs_of(d), pairs_of(d, with_future=False)
    assert len(leads) >= 5 and len(with_future) == keyed + len(leads) and len(without) == keyed
    assert not any(p.lead for p in with_future[:keyed]) and all(p.lead for p in with_future[keyed:])
    for (x, j, lead), pair in zip(leads, with_future[keyed:]):
        assert pair.now is lead and pair.future is x.states[j + 1]
        np.testing.assert_array_equal(pair.action, x.actions[j])


def test_toggle_lead_frames_reach_further_before_a_grasp_or_release(pick_demos):
    """pairs_of(lead_frames=1, toggle_lead_frames=3): three lead states where the action changes the
    gripper the robot arrived with, one elsewhere; the toggles are the grasp and the release."""
    d = load_demos(pick_demos, ["front"], lead_frames=3)
    expected, toggles = 0, 0
    for x in d:
        for j, row in enumerate(x.leads[:len(x.actions)]):
            toggle = j > 0 and (x.actions[j][6] > 0.5) != (x.actions[j - 1][6] > 0.5)
            expected += min(len(row), 3 if toggle else 1)
            toggles += toggle
    pairs = pairs_of(d, True, lead_frames=1, toggle_lead_frames=3)
    assert toggles == 2 * len(d) and sum(p.lead for p in pairs) == expected
    assert len(pairs_of(d, True, 1, None)) < len(pairs) < len(pairs_of(d, True, 3, None))
