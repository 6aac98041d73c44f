"""Keyframes are the expert's waypoints: which snapshots they are, which frames an episode keeps, and
that the action stored at keyframe i is where the robot is at keyframe i + 1 (real PyBullet)."""

import numpy as np
from scipy.spatial.transform import Rotation

from dataengine.sources.pybullet import PyBulletSource
from dataengine.sources.pybullet.keyframes import keyframe_positions, snapshots_to_keep, waypoint_snapshots


def test_waypoint_snapshots_are_the_first_at_or_after_each_end():
    steps = [0, 24, 48, 72, 96, 110]            # the last snapshot is taken after the final hold
    assert waypoint_snapshots(steps, [30, 48, 100, 110]) == [0, 2, 5]
    assert waypoint_snapshots(steps, [5, 49]) == [0, 1, 3, 5]


def test_selected_frames_keep_every_keyframe_and_spread_the_rest():
    keys = [0, 3, 4, 5, 40, 99]
    pick = snapshots_to_keep(100, keys, 12)
    assert len(pick) == 12 and set(keys) <= set(pick) and pick == sorted(pick)
    assert max(np.diff(pick)) <= 20                          # the gaps are filled evenly
    assert snapshots_to_keep(8, keys[:2], 12) == list(range(8))  # short episodes keep everything
    few = snapshots_to_keep(100, keys, 4)                        # more keyframes than frames: a subset of them
    assert len(few) == 4 and set(few) <= set(keys) and few[0] == 0 and few[-1] == 99
    assert keyframe_positions(pick, keys) == [pick.index(k) for k in keys]


def test_the_action_at_a_keyframe_is_the_next_keyframes_pose():
    src = PyBulletSource(PyBulletSource.Params(tasks=["pick_and_place"], cameras=["front"], height=16, width=16,
                                               max_frames=49, normals="none", segmentation=False), "k")
    ep = src.episode(0, seed=3)
    k = ep.keyframes
    assert k[0] == 0 and k[-1] == ep.num_frames - 1 and len(k) >= 6
    for i in range(len(k) - 1):
        a, ee = ep.action[k[i]], ep.ee_pose[k[i + 1]]
        # reached (the next segment has just begun when the frame is recorded)
        assert np.linalg.norm(ee[:3, 3] - a[:3]) < 0.02, (i, ee[:3, 3], a[:3])
        angle = (Rotation.from_matrix(ee[:3, :3]).inv() * Rotation.from_rotvec(a[3:6])).magnitude()
        assert angle < 0.1
    # every frame's action is a waypoint: piecewise constant, changing only right after keyframes
    changes = [t for t in range(1, ep.num_frames) if not np.array_equal(ep.action[t], ep.action[t - 1])]
    assert set(changes) <= set(k)
    assert np.array_equal(ep.state[:, -1], ep.action[:, 6])      # the gripper flag is the one commanded


def test_expert_noise_offsets_the_recorded_waypoints_and_they_are_reached():
    def episode(noise):
        params = PyBulletSource.Params(tasks=["pick_and_place"], cameras=["front"], height=16, width=16,
                                       max_frames=49, normals="none", segmentation=False, expert_noise_m=noise)
        return PyBulletSource(params, "k").episode(0, seed=3)

    clean, noisy, again = episode(0.0), episode(0.01), episode(0.01)
    assert np.array_equal(noisy.action, again.action) and np.array_equal(noisy.state, again.state)
    assert clean.extra["attempt_seed"] == noisy.extra["attempt_seed"]     # the same scene, another path
    kc, kn = clean.keyframes, noisy.keyframes
    assert len(kc) == len(kn)
    offsets = noisy.action[kn[:-1], :3] - clean.action[kc[:-1], :3]
    assert 0.004 < offsets.std() < 0.02, offsets         # about the asked 1 cm per axis, not zero
    np.testing.assert_allclose(noisy.action[kn[:-1], 3:], clean.action[kc[:-1], 3:], atol=1e-6)
    for i in range(len(kn) - 1):      # the offset target is the action, and the robot reaches it
        assert np.linalg.norm(noisy.ee_pose[kn[i + 1]][:3, 3] - noisy.action[kn[i], :3]) < 0.02, i


def test_a_scene_seed_gives_the_same_scenes_and_noise_seeds_other_paths():
    """Two sources with one `scene_seed` build episode i from the same scene whatever seed the plan
    gives; their `noise_seed`s draw the expert noise apart. Without them the plan's seed decides."""
    def source(name, **extra):
        params = PyBulletSource.Params(tasks=["pick_and_place"], cameras=["front"], height=16, width=16,
                                       max_frames=49, normals="none", segmentation=False, expert_noise_m=0.01,
                                       **extra)
        return PyBulletSource(params, name)

    a = source("a", scene_seed=40, noise_seed=1).episode(1, seed=7)
    b = source("b", scene_seed=40, noise_seed=2).episode(1, seed=123)
    assert a.extra["attempt_seed"] == b.extra["attempt_seed"] == 41 and a.instruction == b.instruction
    assert np.array_equal(a.cameras[0].rgb[0], b.cameras[0].rgb[0])           # the same scene at rest
    assert len(a.keyframes) == len(b.keyframes) and not np.array_equal(a.action, b.action)
    plain = source("c").episode(1, seed=41)
    salted = source("c", noise_seed=0).episode(1, seed=41)
    assert np.array_equal(plain.action, salted.action) and not np.array_equal(plain.action, a.action)
