import json
import os
import signal
import subprocess
import sys
import time

import pytest

from dataengine import plugins
from dataengine.build import build
from dataengine.errors import BuildError, InputError
from dataengine.recipe import parse_recipe
from tests.conftest import tiny_recipe, write_recipe


def shard_bytes(root):
    return {p.name: p.read_bytes() for p in sorted((root / "shards").iterdir())}


def test_build_writes_shards_manifest_and_resolved_recipe(tmp_path):
    summary = build(parse_recipe(tiny_recipe()), tmp_path / "ds", progress=False)
    root = tmp_path / "ds"
    manifest = json.loads((root / "manifest.json").read_text())
    assert summary.samples == 12 == manifest["totals"]["samples"]   # 6 episodes x 2 cameras
    assert sum(manifest["splits"].values()) == 12
    assert all(s["samples"] <= 3 for s in manifest["shards"])        # shards.max_samples
    assert not any(s["path"].startswith("/") for s in manifest["shards"])
    assert (root / "recipe.yaml").exists()
    assert manifest["depth"]["metric"]["min"] > 0 and "0.5" in manifest["depth"]["metric"]["quantiles"]
    assert not [p for p in (root / "shards").iterdir() if not p.name.endswith(".tar")]


def test_same_recipe_same_bytes_any_worker_count(tmp_path):
    build(parse_recipe(tiny_recipe()), tmp_path / "a", progress=False)
    build(parse_recipe(tiny_recipe(executor={"workers": 2})), tmp_path / "b", progress=False)
    assert shard_bytes(tmp_path / "a") == shard_bytes(tmp_path / "b")
    build(parse_recipe(tiny_recipe(seed=8)), tmp_path / "c", progress=False)
    assert shard_bytes(tmp_path / "a") != shard_bytes(tmp_path / "c")


def test_resume_redoes_only_unfinished_tasks(tmp_path):
    recipe = parse_recipe(tiny_recipe())
    root = tmp_path / "ds"
    build(recipe, root, progress=False)
    clean = shard_bytes(root)
    # Simulate a crash: one task lost its record, another left a shard and a temp file behind.
    records = sorted((root / "_progress").iterdir())
    records[0].unlink()
    (root / "shards" / ".train-00009-000.tar.123.tmp").write_bytes(b"partial")
    summary = build(recipe, root, progress=False)
    assert summary.tasks_run == 1 and summary.tasks_skipped == len(records) - 1
    assert shard_bytes(root) == clean


def test_output_of_another_recipe_is_refused(tmp_path):
    build(parse_recipe(tiny_recipe()), tmp_path / "ds", progress=False)
    with pytest.raises(InputError, match="different recipe"):
        build(parse_recipe(tiny_recipe(seed=99)), tmp_path / "ds", progress=False)


@pytest.fixture
def failing_source(monkeypatch):
    monkeypatch.setenv(plugins.ENV_VAR, "source:failing=tests.dataengine.failing_source:FailingSource")


def _failing_recipe(policy):
    src = {"name": "bad", "type": "failing", "episodes": 4,
           "params": {"frames": 3, "height": 16, "width": 16, "fail_on": [2]}}
    return parse_recipe(tiny_recipe(sources=[src], on_error=policy, splits={"train": 1.0}))


def test_error_policy_stop_names_the_episode(tmp_path, failing_source):
    with pytest.raises(BuildError, match="episode bad-000002: RuntimeError: simulated failure"):
        build(_failing_recipe("stop"), tmp_path / "ds", progress=False)
    assert not (tmp_path / "ds" / "manifest.json").exists()


def test_error_policy_skip_counts_and_writes_no_partial_episode(tmp_path, failing_source):
    summary = build(_failing_recipe("skip"), tmp_path / "ds", progress=False)
    manifest = json.loads((tmp_path / "ds" / "manifest.json").read_text())
    assert summary.failed_episodes == 1 and summary.samples == 6
    assert manifest["failures"][0]["episode"] == "bad-000002"
    keys = [k for s in manifest["shards"] for k in s["keys"]]
    assert not any(k.startswith("bad-000002") for k in keys)


def _run_cli_build(recipe_path, out):
    return subprocess.Popen([sys.executable, "-m", "dataengine.cli", "build", str(recipe_path), "--out",
                             str(out), "--quiet"], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _kill_when(proc, root, finished_tasks, timeout=60.0):
    """SIGKILL the build's process group once `finished_tasks` completion records exist."""
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        done = len(list((root / "_progress").glob("*.json"))) if (root / "_progress").exists() else 0
        if done >= finished_tasks:
            os.killpg(proc.pid, signal.SIGKILL)   # the whole group: parent and worker processes
            break
        time.sleep(0.005)
    proc.wait()
    return proc.returncode


def test_sigkill_at_any_moment_then_resume_gives_the_clean_samples(tmp_path):
    recipe = tiny_recipe(sources=[{"name": "proc", "type": "procedural", "episodes": 16,
                                   "params": {"frames": 12, "height": 48, "width": 64}}],
                         shards={"max_samples": 3, "episodes_per_task": 1},
                         executor={"workers": 2})
    path = write_recipe(tmp_path / "r.yaml", recipe)
    clean = tmp_path / "clean"
    assert _run_cli_build(path, clean).wait() == 0
    killed = tmp_path / "killed"
    kills = 0
    # Kill before any task finished (during start-up), then at several points mid-build.
    for finished in (0, 2, 5, 9, 13):
        proc = _run_cli_build(path, killed)
        kills += _kill_when(proc, killed, finished) == -signal.SIGKILL
    assert kills >= 3, "the build finished before it could be killed mid-way"
    assert _run_cli_build(path, killed).wait() == 0
    assert shard_bytes(killed) == shard_bytes(clean)
    m_clean = json.loads((clean / "manifest.json").read_text())
    m_killed = json.loads((killed / "manifest.json").read_text())
    assert m_clean["shards"] == m_killed["shards"] and m_clean["totals"] == m_killed["totals"]


def test_a_build_stopped_before_any_task_finished_leaves_nothing_to_block_a_rerun(tmp_path, failing_source):
    """Once a task has finished the folder is a resumable build; before that, nothing is worth
    keeping and a recipe.yaml would refuse the next command with other options."""
    with pytest.raises(BuildError):
        build(_failing_recipe("stop"), tmp_path / "kept", progress=False)    # task 0 done, task 1 failed
    assert (tmp_path / "kept" / "recipe.yaml").exists() and list((tmp_path / "kept" / "_progress").iterdir())
    src = {"name": "bad", "type": "failing", "episodes": 4,
           "params": {"frames": 3, "height": 16, "width": 16, "fail_on": [0]}}
    with pytest.raises(BuildError, match="bad-000000"):
        build(parse_recipe(tiny_recipe(sources=[src], splits={"train": 1.0})), tmp_path / "ds", progress=False)
    assert not (tmp_path / "ds").exists()
    assert build(_failing_recipe("skip"), tmp_path / "ds", progress=False).samples == 6
