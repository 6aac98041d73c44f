"""Every recipe in recipes/ validates as shipped (a bad field fails here, not at the first sample)."""

from pathlib import Path

import pytest

from dataengine.recipe import load_recipe

RECIPES = sorted((Path(__file__).resolve().parents[2] / "recipes").glob("*.yaml"))


def test_there_are_recipes():
    assert {p.name for p in RECIPES} >= {"quickstart.yaml", "pybullet_suite.yaml", "pybullet_4d.yaml"}


@pytest.mark.parametrize("path", RECIPES, ids=[p.stem for p in RECIPES])
def test_recipe_validates(path):
    recipe = load_recipe(path)
    assert recipe.name == path.stem and recipe.sources
