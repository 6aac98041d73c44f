"""Every task: the expert succeeds on fixed seeds, a random policy does not, and the success
predicate holds or fails on hand-set simulator states."""

import numpy as np
import pybullet as p
import pytest

from dataengine.sources.pybullet import PyBulletSource, describe_tasks, sim
from dataengine.sources.pybullet.robot import top_down
from dataengine.sources.pybullet.tasks import DEFAULT_TASKS, TASKS

SRC = PyBulletSource(PyBulletSource.Params(tasks=list(TASKS), cameras=["front"], height=32, width=32),
                     "t")


def test_suite_lists_at_least_twelve_tasks():
    rows = describe_tasks()
    assert len(rows) >= 12 and len(DEFAULT_TASKS) >= 11
    assert all(name and desc for name, desc in rows)
    assert all(len(TASKS[n].instructions) >= 3 for n, _ in rows)


@pytest.mark.parametrize("task", DEFAULT_TASKS)
def test_expert_succeeds_on_fixed_seeds(task):
    for seed in (11, 12):
        assert SRC._simulate(sim.client(), task, seed).success, (task, seed)


def _random_policy(seed):
    rng = np.random.default_rng(seed)

    def policy(run, task):
        for _ in range(6):
            pos = np.array([rng.uniform(-0.15, 0.25), rng.uniform(-0.25, 0.25), rng.uniform(0.05, 0.35)])
            run.move(pos, top_down(rng.uniform(-1.5, 1.5)), max_settle=10)
            run.gripper(bool(rng.random() < 0.5), steps=20)
    return policy


@pytest.mark.parametrize("task", DEFAULT_TASKS)
def test_random_policy_fails(task):
    assert not SRC._simulate(sim.client(), task, 5, policy=_random_policy(5)).success


def _set_pos(cid, uid, xyz):
    _, orn = p.getBasePositionAndOrientation(uid, physicsClientId=cid)
    p.resetBasePositionAndOrientation(uid, xyz, orn, physicsClientId=cid)


def _hand_set(task, t, cid):
    """(success state, failure state) setters per task, from the objects' known geometry."""
    if task == "pick_and_place":
        return (lambda: _set_pos(cid, t.cube, (*t.pad_xy, 0.004 + t.half)),
                lambda: _set_pos(cid, t.cube, (*(t.pad_xy + 0.2), t.half)))
    if task == "stack_blocks":
        base = t.pos(t.blocks[0])
        def good():
            for lvl, b in enumerate(t.blocks[1:], 1):
                _set_pos(cid, b, (base[0], base[1], t.half * (2 * lvl + 1)))
        return good, lambda: _set_pos(cid, t.blocks[1], (base[0] + 0.1, base[1], t.half))
    if task == "put_in_holder":
        return (lambda: _set_pos(cid, t.item, (*t.holder_xy, 0.03)),
                lambda: _set_pos(cid, t.item, (*t.holder_xy, t.height + 0.05)))
    if task == "take_off_scale":
        return (lambda: _set_pos(cid, t.item, (*t.drop_xy, t.half)), lambda: None)
    if task == "open_jar":
        return (lambda: _set_pos(cid, t.lid, (*t.drop_xy, t.lid_h / 2)), lambda: None)
    if task == "lid_off":
        return (lambda: _set_pos(cid, t.lid, (*t.pan_xy, t.height + 0.2)), lambda: None)
    if task in ("open_drawer", "open_microwave"):
        return (lambda: t.set_angle(0.15 if task == "open_drawer" else 1.3), lambda: t.set_angle(0.0))
    if task == "close_box":
        return (lambda: t.set_angle(0.0), lambda: t.set_angle(1.0))
    if task == "push_button":
        def press():
            t.set_angle(-t.travel)
            t.on_step()
        return press, lambda: None
    if task == "sweep_to_dustpan":
        c = (t.pan_lo + t.pan_hi) / 2
        def good():
            for i, d in enumerate(t.dirt):
                _set_pos(cid, d, (c[0] - 0.03 + 0.03 * i, c[1], 0.011))
        return good, lambda: None
    if task == "water_plants":
        def good():
            for i, w in enumerate(t.water):
                _set_pos(cid, w, (t.pot_xy[0] + 0.02 * (i % 3 - 1), t.pot_xy[1], 0.02))
        return good, lambda: None
    if task == "put_knife":
        def lay(yaw, shift):
            d = np.array([np.cos(yaw), np.sin(yaw)])
            xy = t.board_xy + shift - t.blade_half[0] * d
            p.resetBasePositionAndOrientation(t.knife, (*xy, 2 * t.board_half[2] + 0.0005),
                                              p.getQuaternionFromEuler([0, 0, yaw]), physicsClientId=cid)
        # along the board: on it; across it: the blade's tip and the handle's end hang over its sides
        return lambda: lay(t.board_yaw + np.pi, 0.0), lambda: lay(t.board_yaw + np.pi / 2, 0.0)
    raise AssertionError(task)


@pytest.mark.parametrize("task", list(TASKS))
def test_success_predicate_on_hand_set_states(task):
    cid = sim.client()
    world = SRC.build_world(cid, task, 3)
    t = world.task
    good, bad = _hand_set(task, t, cid)
    bad()
    assert not t.success(), "initial or failure state judged a success"
    good()
    assert t.success(), "hand-set success state judged a failure"
