"""The executor's orientation path (controller.orientation_path): scipy's slerp, except near half a
turn, where the shortest way's direction flips with a degree's change of target; there the turn
goes one fixed way round, so nearby targets give nearby paths (and the same arm posture: the
environment test below is water plants' first move, which used to land on two postures)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from dataengine.sources.pybullet.controller import NEAR_HALF_TURN, orientation_path, turn_angle

TOP_DOWN = Rotation.from_euler("x", np.pi)          # the robot's home hand orientation (quat [1, 0, 0, 0])
SIDE = Rotation.from_euler("y", np.pi / 2)           # water plants' side grasp
S = np.linspace(0, 1, 11)


def _apart(qa, qb) -> np.ndarray:
    """Per-row angle (radians) between two quaternion arrays."""
    return (Rotation.from_quat(qa).inv() * Rotation.from_quat(qb)).magnitude()


def test_top_down_to_side_is_a_half_turn():
    # hand-computed: Rx(pi)^-1 Ry(pi/2) = [[0,0,1],[0,-1,0],[1,0,0]], trace -1, so the angle is pi
    assert (TOP_DOWN.inv() * SIDE).magnitude() == pytest.approx(np.pi)


@pytest.mark.parametrize("tilt", [np.radians(1.0), -np.radians(1.0)])
def test_targets_a_degree_apart_turn_the_same_way(tilt):
    q0 = TOP_DOWN.as_quat()
    for axis in ("x", "z"):
        a = (Rotation.from_euler(axis, tilt) * SIDE).as_quat()
        b = (Rotation.from_euler(axis, -tilt) * SIDE).as_quat()
        pa, pb = orientation_path(q0, a, S), orientation_path(q0, b, S)
        assert _apart(pa, pb).max() < np.radians(5)                       # the same way round all along
        assert _apart(pa[-1:], a[None])[0] < 1e-9 and _apart(pa[:1], q0[None])[0] < 1e-9   # ends where asked
    # scipy's shortest way: the midpoints of some such pair are far apart (why the rule exists)
    slerps = [Slerp([0, 1], Rotation.from_quat([q0, (Rotation.from_euler(ax, t) * SIDE).as_quat()]))([0.5]).as_quat()
              for ax in ("x", "z") for t in (tilt, -tilt)]
    assert max(_apart(slerps[i], slerps[j])[0] for i in range(4) for j in range(4)) > np.radians(90)


def test_ordinary_turns_are_scipys_slerp():
    q0, q1 = TOP_DOWN.as_quat(), (Rotation.from_euler("z", 1.2) * TOP_DOWN).as_quat()
    np.testing.assert_array_equal(orientation_path(q0, q1, S), Slerp([0, 1], Rotation.from_quat([q0, q1]))(S).as_quat())
    assert turn_angle(q0, q1) == pytest.approx(1.2)


def test_the_long_way_round_is_timed_as_such():
    q0 = TOP_DOWN.as_quat()
    angles = [turn_angle(q0, (Rotation.from_euler("x", t) * SIDE).as_quat()) for t in (0.02, -0.02)]
    assert all(np.pi - NEAR_HALF_TURN < a < np.pi + NEAR_HALF_TURN for a in angles)
    assert max(angles) > np.pi                                            # one of them goes past half a turn


def test_water_plants_first_move_keeps_the_arm_posture():
    gym = pytest.importorskip("gymnasium")
    import dataengine.envs  # noqa: F401  (registers the ids)

    env = gym.make("dataengine/water_plants-v0", height=16, width=16, control="keyframe")
    env.reset(seed=0)
    task = env.unwrapped.world.task
    pre = task.pos(task.cup) + [-0.12, 0.0, task.h - 0.022 + 0.06]       # the expert's first target
    joints = []
    for rotvec in ([0, np.pi / 2, 0], [-0.003, 1.55, -0.003], [-0.001, 1.587, 0.007]):  # expert's, a policy's
        env.reset(seed=0)
        obs, *_ = env.step(np.array([*pre, *rotvec, 0.0]))
        joints.append(obs["state"][:7])
    assert np.abs(np.array(joints) - joints[0]).max() < np.radians(6), np.degrees(np.array(joints) - joints[0]).round()
