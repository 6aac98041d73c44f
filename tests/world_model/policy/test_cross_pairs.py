"""Cross-execution pairs (training.cross_pairs): the present of one execution of a scene with the
next keyframe and action of another, for executions whose expert plans match."""

from __future__ import annotations

import numpy as np

from world_model.policy.demos import Demo
from world_model.policy.states import State
from world_model.policy.training import cross_pairs


def _demo(eid: str, scene: int, grips: list[float], task: str = "put_knife") -> Demo:
    states = [State({}) for _ in range(len(grips) + 1)]
    actions = np.zeros((len(grips), 7), np.float32)
    actions[:, 6] = grips
    actions[:, 0] = ord(eid)                 # tells whose action a pair carries
    return Demo(eid, task, "put the knife on the board", scene, states, actions)


def test_pairs_join_executions_of_one_scene_with_the_same_plan():
    a, b = _demo("a", 5, [0, 1, 1, 0]), _demo("b", 5, [0, 1, 1, 0])
    other_scene, other_plan = _demo("c", 6, [0, 1, 1, 0]), _demo("d", 5, [0, 0, 1, 0])
    other_task = _demo("e", 5, [0, 1, 1, 0], task="open_jar")
    pairs = cross_pairs([a, b, other_scene, other_plan, other_task])
    assert len(pairs) == 2 * 4 and all(p.cross and not p.lead for p in pairs)
    ab = [p for p in pairs if any(p.now is s for s in a.states)]
    assert len(ab) == 4
    for i, p in enumerate(ab):                 # a's present, b's next keyframe and b's action
        assert p.now is a.states[i] and p.future is b.states[i + 1]
        np.testing.assert_array_equal(p.action, b.actions[i])
    assert cross_pairs([a, other_scene, other_plan]) == []
