"""The source contract: params, episode shapes and ids, determinism, retries, round-robin tasks."""

import pickle

import numpy as np
import pytest
from pydantic import ValidationError

from dataengine.sources.base import make_source
from dataengine.sources.pybullet import PyBulletSource

PARAMS = dict(tasks=["pick_and_place", "push_button"], cameras=["front", "wrist"], height=32,
              width=32, max_frames=12)


def test_params_are_validated():
    with pytest.raises(ValidationError):
        PyBulletSource.Params(tasks=["no_such_task"])
    with pytest.raises(ValidationError):
        PyBulletSource.Params(unknown_key=1)
    with pytest.raises(ValidationError):
        PyBulletSource.Params(randomization={"object_scale": (1.2, 0.9)})


def test_episode_contents_and_round_robin():
    src = make_source("pybullet", "pb", PARAMS)
    pickle.dumps(src)
    ep = src.episode(1, 7)
    ep.check()
    assert ep.episode_id == "pb-000001" and ep.extra["task"] == "push_button"
    assert ep.extra["success"] and ep.embodiment == "franka_panda"
    assert 2 <= ep.num_frames <= 12 and ep.action.shape == (ep.num_frames, 7)
    assert ep.state.shape[1] == len(ep.state_names) == 10
    assert ep.keyframes and ep.keyframes[-1] == ep.num_frames - 1
    front, wrist = ep.cameras
    assert front.depth.dtype == np.float32 and front.normal.dtype == np.float32
    assert front.segmentation.dtype == np.int32 and "robot" in front.segmentation_labels.values()
    assert set(np.unique(front.segmentation)) <= set(front.segmentation_labels)
    assert np.allclose(front.T_world_cam[0], front.T_world_cam[-1])        # fixed camera
    assert not np.allclose(wrist.T_world_cam[0], wrist.T_world_cam[-1])    # moves with the hand
    n = np.linalg.norm(front.normal[front.valid], axis=-1)
    assert np.allclose(n, 1, atol=1e-4) and front.valid.mean() > 0.5
    assert front.provenance["depth"]["name"] == "pybullet_zbuffer"


def test_same_seed_same_episode():
    src = PyBulletSource(PyBulletSource.Params(**PARAMS), "pb")
    a, b = src.episode(0, 3), src.episode(0, 3)
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.action, b.action)
    for ca, cb in zip(a.cameras, b.cameras):
        np.testing.assert_array_equal(ca.rgb, cb.rgb)
        np.testing.assert_array_equal(ca.depth, cb.depth)
    assert a.instruction == b.instruction
    c = src.episode(0, 4)
    assert not np.array_equal(a.state, c.state)


def test_failed_attempts_are_retried_then_raise(monkeypatch):
    src = PyBulletSource(PyBulletSource.Params(**{**PARAMS, "max_attempts": 3}), "pb")
    from dataengine.sources.pybullet.tasks.pick import PickAndPlace
    calls = []
    real = PickAndPlace.success

    def flaky(self):
        calls.append(1)
        return len(calls) > 1 and real(self)
    monkeypatch.setattr(PickAndPlace, "success", flaky)
    ep = src.episode(0, 5)
    assert ep.failed_attempts == 1 and ep.extra["attempt_seed"] != 5
    monkeypatch.setattr(PickAndPlace, "success", lambda self: False)
    with pytest.raises(RuntimeError, match="pick_and_place.*seed 5"):
        src.episode(0, 5)


def test_a_crowded_layout_is_a_failed_attempt(monkeypatch):
    from dataengine.sources.pybullet.tasks.base import NoFreePlace
    from dataengine.sources.pybullet.tasks.pick import PickAndPlace
    src = PyBulletSource(PyBulletSource.Params(**{**PARAMS, "max_attempts": 3}), "pb")
    real, calls = PickAndPlace.build, []

    def crowded_once(self):
        calls.append(1)
        if len(calls) == 1:
            raise NoFreePlace("pick_and_place: no free place")
        real(self)
    monkeypatch.setattr(PickAndPlace, "build", crowded_once)
    ep = src.episode(0, 5)
    assert ep.failed_attempts == 1 and ep.extra["attempt_seed"] != 5
