"""A tiny PyBullet demonstration dataset (real source, real shards) shared by the policy tests."""

from __future__ import annotations

import pytest

pytest.importorskip("pybullet")
pytest.importorskip("gymnasium")


@pytest.fixture(autouse=True)
def one_torch_thread():
    """As the CLI does: tiny models on a shared machine lose far more to thread waits than they gain."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def pick_demos(tmp_path_factory):
    """Two pick_and_place expert episodes, front camera at 32x32, every frame kept."""
    from dataengine.build import build
    from dataengine.recipe import parse_recipe

    recipe = {"name": "pick", "seed": 3, "splits": {"train": 1.0},
              "sources": [{"name": "panda", "type": "pybullet", "episodes": 2,
                           "params": {"tasks": ["pick_and_place"], "cameras": ["front"], "height": 32,
                                      "width": 32, "max_frames": 1000, "normals": "none",
                                      "randomization": {"distractors": False}}}],
              "shards": {"max_samples": 8, "episodes_per_task": 2}, "executor": {"workers": 0}}
    out = tmp_path_factory.mktemp("policy") / "pick"
    build(parse_recipe(recipe, "test"), out, progress=False)
    return out


@pytest.fixture(scope="session")
def two_task_demos(tmp_path_factory):
    """One expert episode each of pick_and_place and push_button, front camera at 32x32."""
    from dataengine.build import build
    from dataengine.recipe import parse_recipe

    recipe = {"name": "two", "seed": 5, "splits": {"train": 1.0},
              "sources": [{"name": "panda", "type": "pybullet", "episodes": 2,
                           "params": {"tasks": ["pick_and_place", "push_button"], "cameras": ["front"],
                                      "height": 32, "width": 32, "max_frames": 1000, "normals": "none",
                                      "randomization": {"distractors": False}}}],
              "shards": {"max_samples": 8, "episodes_per_task": 2}, "executor": {"workers": 0}}
    out = tmp_path_factory.mktemp("policy") / "two"
    build(parse_recipe(recipe, "test"), out, progress=False)
    return out
