"""The Ray executor on a real local Ray cluster (2 CPUs, bound to 127.0.0.1)."""

import importlib.util
import json
import shutil
from pathlib import Path

import pytest

if importlib.util.find_spec("ray") is None:
    pytest.skip("ray is not installed (extra 'ray')", allow_module_level=True)

from dataengine.build import build  # noqa: E402
from dataengine.errors import BuildError  # noqa: E402
from dataengine.recipe import load_recipe, parse_recipe  # noqa: E402
from tests.conftest import tiny_recipe  # noqa: E402

REPO = Path(__file__).resolve().parents[3]
RAY = {"type": "ray", "workers": 2, "max_retries": 1}


@pytest.fixture(scope="module")
def ray_cluster():
    """One local cluster for the module (start-up costs seconds); plug-ins visible to workers."""
    import os

    mp = pytest.MonkeyPatch()
    mp.setenv("DATAENGINE_PLUGINS", "source:crash_once=tests.dataengine.crashing_source:CrashOnceSource")
    mp.setenv("PYTHONPATH", f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    from dataengine.executors.ray import RayExecutor
    from dataengine.recipe import ExecutorConfig

    ray, _ = RayExecutor(ExecutorConfig(**RAY))._connect()
    yield ray
    ray.shutdown()
    mp.undo()


def shards(root):
    return {p.name: p.read_bytes() for p in sorted((root / "shards").glob("*.tar"))}


def test_cluster_listens_on_loopback_only(ray_cluster):
    import psutil

    addresses = set()
    for proc in psutil.Process().children(recursive=True) + [psutil.Process()]:
        try:
            addresses |= {c.laddr.ip for c in proc.net_connections("inet") if c.status == "LISTEN"}
        except psutil.NoSuchProcess:
            continue
    assert addresses and addresses <= {"127.0.0.1", "::ffff:127.0.0.1", "::1"}


def test_quickstart_local_and_ray_give_identical_samples(ray_cluster, tmp_path):
    recipe = load_recipe(REPO / "recipes" / "quickstart.yaml")   # the real quickstart, 2 episodes
    recipe = recipe.model_copy(update={"sources": [s.model_copy(update={"episodes": 2}) for s in recipe.sources]})
    build(recipe, tmp_path / "local", progress=False)
    ray_recipe = recipe.model_copy(update={"executor": recipe.executor.model_copy(update={"type": "ray"})})
    build(ray_recipe, tmp_path / "ray", progress=False)
    assert shards(tmp_path / "local") == shards(tmp_path / "ray")
    local_m = json.loads((tmp_path / "local" / "manifest.json").read_text())
    ray_m = json.loads((tmp_path / "ray" / "manifest.json").read_text())
    assert local_m["shards"] == ray_m["shards"]


def test_build_started_locally_resumed_on_ray(ray_cluster, tmp_path):
    local = parse_recipe(tiny_recipe())
    build(local, tmp_path / "clean", progress=False)
    shutil.copytree(tmp_path / "clean", tmp_path / "half")
    for record in sorted((tmp_path / "half" / "_progress").glob("*.json"))[::2]:
        record.unlink()     # as if the local build had been killed half-way
    summary = build(parse_recipe(tiny_recipe(executor=RAY)), tmp_path / "half", progress=False)
    assert summary.tasks_run > 0 and summary.tasks_skipped > 0
    assert shards(tmp_path / "half") == shards(tmp_path / "clean")


def _crash_recipe(tmp_path, always, on_error="stop"):
    src = {"name": "c", "type": "crash_once", "episodes": 4,
           "params": {"frames": 3, "height": 16, "width": 16, "crash_on": 1,
                      "marker_dir": str(tmp_path), "always": always}}
    return parse_recipe(tiny_recipe(sources=[src], executor=RAY, on_error=on_error,
                                    splits={"train": 1.0}, shards={"episodes_per_task": 1}))


def test_killed_worker_is_retried_and_the_build_is_complete(ray_cluster, tmp_path):
    summary = build(_crash_recipe(tmp_path, always=False), tmp_path / "ds", progress=False)
    assert (tmp_path / "crashed-1").exists()       # the worker really died once
    assert summary.samples == 8 and summary.failed_episodes == 0


def test_worker_that_keeps_dying_is_reported_not_dropped(ray_cluster, tmp_path):
    with pytest.raises(BuildError, match="task train-00001: worker failed 2 times"):
        build(_crash_recipe(tmp_path, always=True), tmp_path / "stop", progress=False)
    summary = build(_crash_recipe(tmp_path, always=True, on_error="skip"), tmp_path / "skip", progress=False)
    manifest = json.loads((tmp_path / "skip" / "manifest.json").read_text())
    assert summary.failed_episodes == 1 and summary.samples == 6
    assert manifest["failures"][0]["episode"] == "c-000001"
    assert not (tmp_path / "skip" / "_progress" / "train-00001.json").exists()   # a rerun redoes it


def test_actor_pool_gives_the_same_samples_and_survives_a_crash(ray_cluster, tmp_path):
    actors = {**RAY, "actors": 2}
    build(parse_recipe(tiny_recipe(executor=actors, annotators=[{"type": "normals_from_depth"}])),
          tmp_path / "actors", progress=False)
    local_annotated = parse_recipe(tiny_recipe(annotators=[{"type": "normals_from_depth"}]))
    build(local_annotated, tmp_path / "local_annotated", progress=False)
    assert shards(tmp_path / "actors") == shards(tmp_path / "local_annotated")
    recipe = _crash_recipe(tmp_path, always=False)
    recipe = recipe.model_copy(update={"executor": recipe.executor.model_copy(update={"actors": 2})})
    summary = build(recipe, tmp_path / "crash", progress=False)
    assert (tmp_path / "crashed-1").exists() and summary.samples == 8
