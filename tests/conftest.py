"""Shared fixtures: tiny recipes and datasets built with the real pipeline (procedural source)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml


def tiny_recipe(**overrides) -> dict:
    recipe = {
        "name": "tiny",
        "seed": 7,
        "sources": [{"name": "proc", "type": "procedural", "episodes": 6,
                     "params": {"frames": 6, "height": 24, "width": 32, "cameras": ["front", "left"]}}],
        "splits": {"train": 0.7, "val": 0.3},
        "shards": {"max_samples": 3, "episodes_per_task": 2},
        "executor": {"workers": 0},
    }
    recipe.update(overrides)
    return recipe


def write_recipe(path: Path, recipe: dict) -> Path:
    path.write_text(yaml.safe_dump(recipe))
    return path


@pytest.fixture
def recipe_file(tmp_path) -> Path:
    return write_recipe(tmp_path / "tiny.yaml", tiny_recipe())


@pytest.fixture(scope="session")
def built_dataset(tmp_path_factory) -> Path:
    """A built 12-sample dataset shared (read-only) by loader and verify tests."""
    from dataengine.build import build
    from dataengine.recipe import parse_recipe

    out = tmp_path_factory.mktemp("ds") / "tiny"
    build(parse_recipe(tiny_recipe()), out, progress=False)
    return out
