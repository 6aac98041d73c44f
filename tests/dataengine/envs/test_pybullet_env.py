"""The Gymnasium environments: registration, Gymnasium's own checker, determinism per seed, and an
expert episode's keyframe actions replayed through `step` succeeding (real PyBullet)."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import dataengine.envs  # noqa: E402,F401  (registers the ids)
from dataengine.envs import ENV_IDS  # noqa: E402
from dataengine.sources.pybullet import PyBulletSource  # noqa: E402
from dataengine.sources.pybullet.tasks import TASKS  # noqa: E402


def test_one_id_per_task():
    assert set(ENV_IDS) == set(TASKS)
    assert ENV_IDS["open_drawer"] == "dataengine/open_drawer-v0" and all(i in gym.registry for i in ENV_IDS.values())


def test_passes_the_gymnasium_checker():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("dataengine/open_drawer-v0", cameras=("front", "wrist"), height=24, width=24)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=1)
    assert set(obs["cameras"]) == {"front", "wrist"} and obs["points"].shape == (1024, 3)
    assert info["success"] is False and "drawer" in info["instruction"]


@pytest.mark.parametrize("control", ["keyframe", "frame"])
def test_same_seed_same_scene_and_steps(control):
    def rollout():
        env = gym.make("dataengine/pick_and_place-v0", height=24, width=24, control=control)
        obs, _ = env.reset(seed=4)
        a = np.array([0.45, 0.05, 0.4, np.pi, 0, 0, 0], np.float32)
        for _ in range(3):
            obs, *_ = env.step(a)
        return obs
    a, b = rollout(), rollout()
    assert np.array_equal(a["cameras"]["front"]["rgb"], b["cameras"]["front"]["rgb"])
    assert np.array_equal(a["state"], b["state"])


def test_bad_actions_are_named():
    env = gym.make("dataengine/pick_and_place-v0", height=24, width=24)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="7 finite numbers"):
        env.step(np.full(7, np.nan, np.float32))
    with pytest.raises(ValueError, match="control must be one of"):
        gym.make("dataengine/pick_and_place-v0", control="joints")


@pytest.mark.parametrize("task,seed", [("close_box", 0), ("water_plants", 1), ("put_knife", 2)])
def test_keyframe_actions_replayed_through_step_solve_the_task(task, seed):
    """The dataset's actions at its keyframes are what the environment executes: replaying them,
    one step each, solves the task (the arcs and pours of the hard tasks included)."""
    src = PyBulletSource(PyBulletSource.Params(tasks=[task], cameras=["front"], height=16, width=16,
                                               max_frames=49, normals="none", segmentation=False), "x")
    ep = src.episode(0, seed=seed)
    assert ep.keyframes[0] == 0 and ep.keyframes[-1] == ep.num_frames - 1
    env = gym.make(ENV_IDS[task], height=16, width=16, points=64)
    env.reset(seed=ep.extra["attempt_seed"])
    results = [env.step(ep.action[k]) for k in ep.keyframes]
    assert any(r[4]["success"] for r in results)
    assert not results[0][4]["success"]


def test_ee_pose_is_the_shards_measured_hand_pose():
    """The observation's `ee_pose` is the end effector's measured pose as the episode records it
    (the same scene at reset), and after a keyframe step it sits at the commanded waypoint."""
    src = PyBulletSource(PyBulletSource.Params(tasks=["pick_and_place"], cameras=["front"], height=16,
                                               width=16, max_frames=30, normals="none", segmentation=False), "x")
    ep = src.episode(0, seed=3)
    env = gym.make(ENV_IDS["pick_and_place"], height=16, width=16, points=64)
    obs, _ = env.reset(seed=ep.extra["attempt_seed"])
    assert obs["ee_pose"].shape == (4, 4) and obs["ee_pose"].dtype == np.float32
    np.testing.assert_allclose(obs["ee_pose"], ep.ee_pose[0], atol=1e-4)
    action = ep.action[ep.keyframes[0]]
    obs, *_ = env.step(action)
    assert np.linalg.norm(obs["ee_pose"][:3, 3] - action[:3]) < 0.01
    assert np.allclose(obs["ee_pose"][:3, :3] @ obs["ee_pose"][:3, :3].T, np.eye(3), atol=1e-5)
