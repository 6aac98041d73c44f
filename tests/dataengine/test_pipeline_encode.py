"""EncodeSamples: per-camera jobs on helper threads keep order, and a failing camera fails its
whole episode under the error policy (no partial episode reaches a shard)."""

import pytest

from dataengine.errors import BuildError
from dataengine.format import Encoding
from dataengine.pipeline import EncodeSamples, TaskContext
from dataengine.plan import Task
from dataengine.sources import make_source
from dataengine.store import LocalStore

PARAMS = {"frames": 4, "height": 16, "width": 24, "cameras": ["front", "left", "right"]}


def _episodes(n=3):
    src = make_source("procedural", "proc", PARAMS)
    return [src.episode(i, 100 + i) for i in range(n)]


def _run(episodes, on_error, tmp_path):
    ctx = TaskContext(Task("train-00000", "train", ()), LocalStore(str(tmp_path)), on_error)
    step = EncodeSamples(Encoding(), {"proc": {"source": "procedural"}})
    return list(step.run(iter(episodes), ctx)), ctx


def test_samples_keep_episode_and_camera_order(tmp_path):
    eps = _episodes()
    batches, ctx = _run(eps, "stop", tmp_path)
    assert [[s["__key__"] for s in b] for b in batches] == \
        [[f"{ep.episode_id}_{cam.name}" for cam in ep.cameras] for ep in eps]
    assert ctx.counters["episodes"] == 3 and not ctx.failures


def test_one_failing_camera_drops_its_whole_episode_under_skip(tmp_path):
    eps = _episodes()
    eps[1].cameras[2].name = "not a valid key!"      # sample_key refuses it: only this job fails
    batches, ctx = _run(eps, "skip", tmp_path)
    assert [b[0]["__key__"].rsplit("_", 1)[0] for b in batches] == [eps[0].episode_id, eps[2].episode_id]
    assert all(len(b) == 3 for b in batches)
    assert ctx.counters["failed_episodes"] == 1 and ctx.failures[0]["episode"] == eps[1].episode_id


def test_one_failing_camera_stops_the_task_under_stop(tmp_path):
    eps = _episodes(2)
    eps[0].cameras[0].name = "bad name"
    with pytest.raises(BuildError, match=eps[0].episode_id):
        _run(eps, "stop", tmp_path)
