import json
import subprocess
import sys

from tests.conftest import tiny_recipe, write_recipe


def cli(*args):
    return subprocess.run([sys.executable, "-m", "dataengine.cli", *map(str, args)],
                          capture_output=True, text=True)


def test_build_shows_progress_and_summary_then_info(tmp_path):
    recipe = write_recipe(tmp_path / "r.yaml", tiny_recipe())
    proc = cli("build", recipe, "--out", tmp_path / "ds")
    assert proc.returncode == 0, proc.stderr
    assert "build tiny" in proc.stderr and "ep/s" in proc.stderr     # tqdm bar with rate
    assert "12 samples" in proc.stdout and "failed episodes" in proc.stdout
    rerun = cli("build", recipe, "--out", tmp_path / "ds", "--quiet")
    assert rerun.returncode == 0 and "0 tasks run" in rerun.stdout
    info = cli("info", tmp_path / "ds")
    assert info.returncode == 0 and "12 samples" in info.stdout and "depth (metric)" in info.stdout
    data = json.loads(cli("info", tmp_path / "ds", "--json").stdout)
    assert data["totals"]["samples"] == 12 and "shards" not in data


def test_workers_and_seed_overrides(tmp_path):
    recipe = write_recipe(tmp_path / "r.yaml", tiny_recipe())
    assert cli("build", recipe, "--out", tmp_path / "a", "--workers", "2", "--seed", "5", "--quiet").returncode == 0
    manifest = json.loads((tmp_path / "a" / "manifest.json").read_text())
    assert manifest["seed"] == 5


def test_missing_recipe_is_bad_input(tmp_path):
    proc = cli("build", tmp_path / "missing.yaml")
    assert proc.returncode == 2 and "missing.yaml" in proc.stderr
