import subprocess
import sys

import pytest

from dataengine.errors import RecipeError
from dataengine.recipe import load_recipe, parse_recipe
from tests.conftest import tiny_recipe, write_recipe


@pytest.mark.parametrize("patch, message", [
    ({"sources": [{"name": "p", "type": "procedural", "episods": 3}]}, r"sources\[0\]\.episods: Extra inputs"),
    ({"sources": [{"name": "p", "type": "nope"}]}, r"sources\[0\]\.type: .*unknown source type 'nope'"),
    ({"sources": [{"name": "p", "type": "procedural", "params": {"frames": "many"}}]},
     r"sources\[0\]\.params\.frames: .*integer"),
    ({"sources": [{"name": "p", "type": "procedural", "params": {"height": -4}}]},
     r"sources\[0\]\.params\.height: .*greater than or equal"),
    ({"sources": []}, r"sources: List should have at least 1"),
    ({"splits": {"train": 0.5}}, r"splits: .*sum to 1"),
    ({"shards": {"max_bytes": "lots"}}, r"shards\.max_bytes: .*size like"),
    ({"annotators": [{"type": "normals_from_depth", "params": {"overwrite": "sometimes"}}]},
     r"annotators\[0\]\.params\.overwrite"),
    ({"seed": -1}, r"seed: .*greater than or equal to 0"),
])
def test_bad_recipe_names_file_key_and_expectation(tmp_path, patch, message):
    path = write_recipe(tmp_path / "bad.yaml", tiny_recipe(**patch))
    with pytest.raises(RecipeError, match=message) as info:
        load_recipe(path)
    assert str(path) in str(info.value)


def test_bad_recipe_exits_2_and_writes_nothing(tmp_path):
    path = write_recipe(tmp_path / "bad.yaml", tiny_recipe(shards={"max_samples": 0}))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "dataengine.cli", "build", str(path), "--out", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "shards.max_samples" in proc.stderr and "bad.yaml" in proc.stderr
    assert not out.exists()


def test_yaml_syntax_error_and_missing_file(tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(RecipeError, match="broken.yaml: not valid YAML"):
        load_recipe(bad)
    with pytest.raises(RecipeError, match="cannot read recipe"):
        load_recipe(tmp_path / "missing.yaml")


def test_defaults_are_resolved_and_hash_ignores_executor():
    a = parse_recipe(tiny_recipe())
    assert a.sources[0].params["fov_deg"] == 60.0   # the source's defaults are filled in
    b = parse_recipe(tiny_recipe(executor={"workers": 5}))
    c = parse_recipe(tiny_recipe(seed=8))
    assert a.content_hash() == b.content_hash() != c.content_hash()
    assert parse_recipe(__import__("yaml").safe_load(a.to_yaml())) == a


def test_a_later_parameter_at_its_default_leaves_the_identity_alone():
    def pybullet(**params):
        return parse_recipe({"name": "p", "seed": 0, "sources": [{"name": "s", "type": "pybullet", "episodes": 1,
                                                                  "params": params}]})

    plain, zero, noisy = pybullet(), pybullet(expert_noise_m=0.0), pybullet(expert_noise_m=0.005)
    assert "expert_noise_m" not in plain.sources[0].params and "expert_noise_m" not in zero.sources[0].params
    assert noisy.sources[0].params["expert_noise_m"] == 0.005
    assert plain.content_hash() == zero.content_hash() != noisy.content_hash()


def test_builtins_are_the_entry_points_of_pyproject():
    """One registry: pyproject's entry points are what the installed package registers, every
    one of them loads, and the built-in sources include pybullet (a stale install fails here)."""
    import tomllib
    from pathlib import Path

    from dataengine import plugins

    project = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())
    declared = project["project"]["entry-points"]
    for kind, group in plugins.GROUPS.items():
        builtins = {n: t for n, (t, where) in plugins._registry(kind).items() if where == "built-in"}
        assert builtins == declared[group], f"{group}: reinstall (pip install -e .) after editing pyproject"
        for name in builtins:
            plugins.load_class(kind, name)
    assert "pybullet" in declared["dataengine.sources"]
