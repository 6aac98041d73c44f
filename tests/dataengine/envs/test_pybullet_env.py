"""The Gymnasium environments: registration, Gymnasium's own checker, determinism per seed, and an
expert episode's recorded actions replayed through `step` succeeding (real PyBullet)."""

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


def test_same_seed_same_scene_and_steps():
    def rollout():
        env = gym.make("dataengine/pick_and_place-v0", height=24, width=24)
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


def test_an_experts_recorded_actions_succeed_through_step():
    """The dataset's actions are what the environment executes: replaying them solves the task."""
    src = PyBulletSource(PyBulletSource.Params(tasks=["pick_and_place"], cameras=["front"], height=24, width=24,
                                               max_frames=1000, normals="none", segmentation=False), "x")
    ep = src.episode(0, seed=0)
    env = gym.make("dataengine/pick_and_place-v0", height=24, width=24, max_steps=2000)
    env.reset(seed=ep.extra["attempt_seed"])
    results = [env.step(a) for a in ep.action]
    assert any(r[4]["success"] for r in results)
    assert not results[0][4]["success"]
