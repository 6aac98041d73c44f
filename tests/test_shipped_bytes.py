"""The fast shipped recipes build byte-identical shards to the recorded digests: refactors (issue 14's
moves, a new modality table) must not change a single stored byte. PNG bytes depend on the OpenCV and
zlib builds, so the digests hold for the versions in constraints.txt.

A change that is meant to change the bytes (new keyframes, a new task) records new digests with
`python -m tests.test_shipped_bytes --write` from the repository root (run as a module: as a file
path, tests/ would shadow the real packages), and says so in its commit."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DIGESTS = ROOT / "tests" / "data" / "shipped_recipe_digests.json"
RECIPES = ("quickstart", "procedural", "pybullet_4d")


def _build(name: str, out: Path) -> dict[str, str]:
    from dataengine.build import build
    from dataengine.recipe import load_recipe

    build(load_recipe(ROOT / "recipes" / f"{name}.yaml"), out, progress=False)
    manifest = json.loads((out / "manifest.json").read_text())
    return {s["path"]: s["sha256"] for s in manifest["shards"]}


@pytest.mark.parametrize("name", RECIPES)
def test_shipped_recipe_bytes_unchanged(name, tmp_path):
    expected = json.loads(DIGESTS.read_text())[name]
    assert _build(name, tmp_path / name) == expected


@pytest.mark.parametrize("name", ["quickstart", "procedural", "pybullet_4d", "pybullet_suite", "real_videos",
                                  "world_model"])
def test_shipped_recipe_identity_unchanged(name):
    """Every shipped recipe (the suite, real videos and world_model too, too slow to build here) keeps its
    hash: a new source parameter whose default fills into resolved recipes would change it, so
    existing builds could no longer resume and every sample's provenance would change."""
    from dataengine.recipe import load_recipe

    expected = json.loads(DIGESTS.read_text())["recipe_hashes"][name]
    assert load_recipe(ROOT / "recipes" / f"{name}.yaml").content_hash() == expected


if __name__ == "__main__" and "--write" in sys.argv:
    import tempfile

    data = json.loads(DIGESTS.read_text())
    with tempfile.TemporaryDirectory() as tmp:
        for name in RECIPES:
            data[name] = _build(name, Path(tmp) / name)
    DIGESTS.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
