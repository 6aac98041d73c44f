"""Hostile recipes, plug-in specs and `annotate` arguments: each is generated here in tmp_path, fed
to the real CLI in a subprocess, and must exit 2 with an `error:` line naming the file (or option)
and the key, no traceback, and no output folder. Memory-bound cases run under RLIMIT_AS so that an
unbounded expansion fails the test instead of swapping the machine.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

import dataengine
from dataengine.errors import RecipeError
from dataengine.limits import MAX_RECIPE_BYTES
from dataengine.recipe import parse_recipe
from tests.conftest import tiny_recipe, write_recipe

MEMORY_LIMIT = 2 << 30          # 2 GiB of address space: ample for a real build of a tiny recipe
PACKAGE_ROOT = Path(dataengine.__file__).resolve().parents[1]   # the checkout under test


def _limit_memory():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def cli(*args, env: dict | None = None, bounded: bool = False) -> subprocess.CompletedProcess:
    # PYTHONPATH pins the subprocess to the same checkout as this test process
    full_env = {**os.environ, **(env or {})}
    paths = [str(PACKAGE_ROOT), full_env.get("PYTHONPATH")]
    full_env["PYTHONPATH"] = os.pathsep.join(filter(None, paths))
    return subprocess.run([sys.executable, "-m", "dataengine.cli", *map(str, args)],
                          capture_output=True, text=True, env=full_env, timeout=120,
                          preexec_fn=_limit_memory if bounded else None)


def build(recipe: Path, out: Path, **kw) -> subprocess.CompletedProcess:
    return cli("build", recipe, "--out", out, "--quiet", **kw)


def assert_rejected(proc: subprocess.CompletedProcess, out: Path, *needles: str) -> None:
    """Exit 2, one `error:` message holding every needle, no traceback, nothing written."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-3000:])
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert "error:" in proc.stderr
    for needle in needles:
        assert needle in proc.stderr, (needle, proc.stderr[-3000:])
    assert not out.exists()


def alias_bomb(levels: int = 9, width: int = 9) -> str:
    """The billion-laughs document: `width ** levels` strings (9^9 = 387M) in 10 lines."""
    lines = [f"l0: &l0 [{', '.join(['lol'] * width)}]"]
    for i in range(1, levels):
        lines.append(f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * width)}]")
    return "\n".join(lines)


def yaml_text(recipe: dict) -> str:
    return yaml.safe_dump(recipe, sort_keys=False)


# --- YAML aliases ---------------------------------------------------------------------------

@pytest.mark.parametrize("where, template", [
    ("name", "{bomb}\nname: *l8\nsources: [{{name: p, type: procedural, episodes: 2}}]\n"),
    ("params", ("{bomb}\nname: t\nsources: [{{name: p, type: procedural, episodes: 2, "
                "params: {{frames: 4, extra: *l8}}}}]\n")),
    ("cameras", ("{bomb}\nname: t\nsources: [{{name: p, type: procedural, episodes: 2, "
                 "params: {{cameras: *l8}}}}]\n")),
])
def test_alias_bomb_is_rejected_in_bounded_memory(tmp_path, where, template):
    path = tmp_path / f"bomb_{where}.yaml"
    path.write_text(template.format(bomb=alias_bomb()))
    proc = build(path, tmp_path / "out", bounded=True)
    assert_rejected(proc, tmp_path / "out", str(path), "expands to more than", "alias")
    assert len(proc.stderr) < 2000       # and nothing expanded was printed


def test_alias_bomb_through_python_api_is_bounded(tmp_path):
    # Shared Python objects are the API's aliases: parse_recipe must not walk them unboundedly.
    script = ("import resource, sys\n"
              f"resource.setrlimit(resource.RLIMIT_AS, ({MEMORY_LIMIT}, {MEMORY_LIMIT}))\n"
              "from dataengine.errors import RecipeError\n"
              "from dataengine.recipe import parse_recipe\n"
              "x = ['lol'] * 9\n"
              "for _ in range(8): x = [x] * 9\n"
              "try: parse_recipe({'name': x, 'sources': [{'name': 'p', 'type': 'procedural'}]}, 'api')\n"
              "except RecipeError as e: print(str(e)[:300]); sys.exit(2)\n")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(PACKAGE_ROOT)})
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "api: name" in proc.stdout and "more than" in proc.stdout


def test_recursive_alias_is_rejected(tmp_path):
    path = tmp_path / "recursive.yaml"
    path.write_text("name: t\nsources: &s\n  - *s\n")
    assert_rejected(build(path, tmp_path / "out", bounded=True), tmp_path / "out",
                    str(path), "sources[0]", "recursive alias")


def test_aliases_within_the_budget_still_work(tmp_path):
    # The documented choice: aliases are allowed (sharing params), only their expansion is bounded.
    path = tmp_path / "shared.yaml"
    path.write_text("name: shared\nexecutor: {workers: 0}\nsources:\n"
                    "  - {name: a, type: procedural, episodes: 1,\n"
                    "     params: &p {frames: 2, height: 16, width: 16}}\n"
                    "  - {name: b, type: procedural, episodes: 1, params: *p}\n")
    proc = build(path, tmp_path / "out", bounded=True)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_error_never_echoes_a_huge_value(tmp_path):
    path = tmp_path / "huge.yaml"
    path.write_text(yaml_text(tiny_recipe(name="X" * 400_000, seed=[list(range(1000))] * 50)))
    proc = build(path, tmp_path / "out")
    assert_rejected(proc, tmp_path / "out", str(path), "name:", "seed:")
    assert len(proc.stderr) < 2000, len(proc.stderr)


# --- duplicate keys, nan/inf, malformed YAML --------------------------------------------------

@pytest.mark.parametrize("text, needles", [
    ("name: t\nseed: 1\nsources: [{name: p, type: procedural}]\nseed: 2\n",
     ["line 4", "seed", "duplicate key 'seed'", "line 2"]),
    (("name: t\nsources:\n  - name: p\n    type: procedural\n    params:\n      height: 16\n"
      "      height: 999999\n"), ["line 7", "sources[0].params.height", "duplicate key 'height'"]),
    ("name: t\nsources:\n  - {name: p, type: procedural, episodes: 2, episodes: 900000}\n",
     ["line 3", "sources[0].episodes", "duplicate key 'episodes'"]),
])
def test_duplicate_keys_are_rejected(tmp_path, text, needles):
    path = tmp_path / "dup.yaml"
    path.write_text(text)
    assert_rejected(build(path, tmp_path / "out"), tmp_path / "out", str(path), *needles)


@pytest.mark.parametrize("patch, loc", [
    ({"sources": [{"name": "p", "type": "procedural", "episodes": 2, "params": {"fps": "<.inf>"}}]},
     "sources[0].params.fps"),
    ({"sources": [{"name": "p", "type": "procedural", "episodes": 2, "params": {"fov_deg": "<.nan>"}}]},
     "sources[0].params.fov_deg"),
    ({"splits": {"train": "<.nan>"}}, "splits.train"),
    ({"executor": {"workers": 0, "num_gpus": "<1e999>"}}, "executor.num_gpus"),
    ({"executor": {"workers": 0, "num_gpus": "<-.inf>"}}, "executor.num_gpus"),
])
def test_non_finite_floats_are_rejected(tmp_path, patch, loc):
    text = yaml_text(tiny_recipe(**patch))
    for literal in (".inf", ".nan", "1e999", "-.inf"):   # plain YAML literals, not strings
        text = text.replace(f"'<{literal}>'", literal).replace(f"<{literal}>", literal)
    path = tmp_path / "nonfinite.yaml"
    path.write_text(text)
    assert_rejected(build(path, tmp_path / "out"), tmp_path / "out", str(path), loc, "not a finite number")


def test_non_finite_strings_coerced_by_validation_are_rejected(tmp_path):
    # pydantic turns the string "inf" into a float inf; the validated recipe is checked too
    path = write_recipe(tmp_path / "inf_string.yaml", tiny_recipe(
        sources=[{"name": "p", "type": "procedural", "episodes": 2, "params": {"fps": "inf"}}]))
    assert_rejected(build(path, tmp_path / "out"), tmp_path / "out",
                    str(path), "sources[0].params.fps", "not a finite number")


def test_non_finite_through_python_api_names_key_path():
    with pytest.raises(RecipeError, match=r"api: sources\[0\]\.params\.fps: nan is not a finite"):
        parse_recipe(tiny_recipe(sources=[{"name": "p", "type": "procedural",
                                           "params": {"fps": float("nan")}}]), "api")


@pytest.mark.parametrize("kind", ["too_large", "binary", "deep", "long_int"])
def test_malformed_files_are_named_errors(tmp_path, kind):
    path = tmp_path / f"{kind}.yaml"
    text = yaml_text(tiny_recipe())
    if kind == "too_large":       # a valid recipe padded past the 1 MiB cap with a comment
        path.write_text(text + "#" + "x" * MAX_RECIPE_BYTES + "\n")
        needles = ["at most", "bytes"]
    elif kind == "binary":        # not UTF-8: read_text() raised UnicodeDecodeError before
        path.write_bytes(b"name: t\n\xff\xfe\x00garbage")
        needles = ["not valid YAML"]
    elif kind == "deep":          # PyYAML's composer recurses: this was a RecursionError
        path.write_text("name: " + "[" * 5000 + "]" * 5000 + "\n")
        needles = ["not valid YAML", "nested too deeply"]
    else:                         # int() refuses > 4300 digits with a ValueError
        path.write_text(text + "max_failures: 1" + "0" * 5000 + "\n")
        needles = ["not valid YAML", "digits"]
    assert_rejected(build(path, tmp_path / "out"), tmp_path / "out", str(path), *needles)


# --- upper bounds on episodes, frames, image sizes ----------------------------------------------

EPISODES = "less than or equal to 1000000"
FRAMES = "at most 10000 frames per episode"
SIDE = "at most 4096 pixels"
FPS = "at most 1000 frames per second"


@pytest.mark.parametrize("source, loc, expected", [
    ({"type": "procedural", "episodes": 5_000_000}, "sources[0].episodes", EPISODES),
    ({"type": "lerobot", "episodes": 2_000_000, "params": {"root": "nowhere"}}, "sources[0].episodes",
     EPISODES),
    ({"type": "video", "params": {"paths": ["x.mp4"], "resize": [100_000, 64]}},
     "sources[0].params.resize", SIDE),
    ({"type": "video", "params": {"paths": ["x.mp4"], "num_frames": 1_000_000}},
     "sources[0].params.num_frames", FRAMES),
    ({"type": "frame_folder", "params": {"paths": ["f"], "max_frames": 1_000_000}},
     "sources[0].params.max_frames", FRAMES),
    ({"type": "frame_folder", "params": {"paths": ["f"], "source_fps": 1e7}},
     "sources[0].params.source_fps", FPS),
    ({"type": "mcap", "params": {"paths": ["x.mcap"], "resize_short": 100_000}},
     "sources[0].params.resize_short", SIDE),
    ({"type": "mcap", "params": {"paths": ["x.mcap"], "crop": [5000, 5000]}},
     "sources[0].params.crop", SIDE),
    ({"type": "mcap", "params": {"paths": ["x.mcap"], "fps": 1e6}}, "sources[0].params.fps", FPS),
])
def test_size_limits_are_checked_before_any_work(tmp_path, source, loc, expected):
    # the inputs named do not exist: reaching them (planning, decoding) would be a different error
    path = write_recipe(tmp_path / "big.yaml", tiny_recipe(sources=[{"name": "s", **source}]))
    assert_rejected(build(path, tmp_path / "out"), tmp_path / "out", str(path), loc, expected)


@pytest.mark.parametrize("args, needles", [
    (["--resize", "100000", "64"], ["argument --resize", "4096"]),
    (["--crop", "64", "999999"], ["argument --crop", "4096"]),
    (["--num-frames", "1000000"], ["argument --num-frames", "10000"]),
    (["--num-frames", "9" * 5000], ["argument --num-frames", "expected an integer"]),
    (["--fps", "inf"], ["<dataengine annotate>", "sources[0].params.fps", "not a finite number"]),
    (["--set", "flow.x={" + alias_bomb().replace("\n", ", ") + ", all: *l8}"],
     ["--set flow.x", "expands to more than"]),
])
def test_annotate_bounds_arguments_before_any_work(tmp_path, args, needles):
    clip = tmp_path / "clip.mp4"
    clip.write_bytes(b"not really a video")   # never decoded: the arguments fail first
    out = tmp_path / "out"
    proc = cli("annotate", clip, "--out", out, "--quiet", *args, bounded=True)
    assert_rejected(proc, out, *needles)


# --- plug-in specs in the environment and in entry points ---------------------------------------

@pytest.mark.parametrize("spec", [
    "source:foo",                       # no =MODULE:ATTR
    "foo=bar:Baz",                      # no KIND
    "sorce:foo=m:Cls",                  # unknown KIND
    "source:foo=not a module",          # not MODULE:ATTR
    "source:=m:Cls",                    # empty NAME
    "source:foo=pkg.mod",               # no :ATTR
])
def test_bad_plugin_variable_is_a_named_error(tmp_path, spec):
    path = write_recipe(tmp_path / "r.yaml", tiny_recipe())
    proc = build(path, tmp_path / "out", env={"DATAENGINE_PLUGINS": f"annotator:ok=m:C,{spec}"})
    assert_rejected(proc, tmp_path / "out", str(path), "sources[0].type", "DATAENGINE_PLUGINS entry",
                    repr(spec), "expected KIND:NAME=MODULE:ATTR")


@pytest.mark.parametrize("body, needles", [
    ("raise RuntimeError('plug-in exploded at import')\n",
     ["failed to load", "RuntimeError", "plug-in exploded"]),
    ("class Source:\n    pass\n", ["expected a class with a pydantic `Params` model"]),
    ("Source = 42\n", ["expected a class with a pydantic `Params` model"]),
])
def test_failing_plugin_module_is_a_named_error(tmp_path, body, needles):
    (tmp_path / "bad_plugin_mod.py").write_text(body)
    path = write_recipe(tmp_path / "r.yaml", tiny_recipe(
        sources=[{"name": "p", "type": "mine", "episodes": 2}]))
    env = {"DATAENGINE_PLUGINS": "source:mine=bad_plugin_mod:Source", "PYTHONPATH": str(tmp_path)}
    assert_rejected(build(path, tmp_path / "out", env=env), tmp_path / "out",
                    str(path), "sources[0].type", "source 'mine'", "DATAENGINE_PLUGINS", *needles)


@pytest.mark.parametrize("value", [":Foo", "nocolon", "a b:C"])
def test_bad_entry_point_is_a_named_error(tmp_path, value):
    dist = tmp_path / "site" / "hostile_plugin-0.1.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: hostile-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(f"[dataengine.sources]\nbadep = {value}\n")
    path = write_recipe(tmp_path / "r.yaml", tiny_recipe(
        sources=[{"name": "p", "type": "badep", "episodes": 2}]))
    proc = build(path, tmp_path / "out", env={"PYTHONPATH": str(tmp_path / "site")})
    assert_rejected(proc, tmp_path / "out", str(path), "sources[0].type",
                    "entry point 'badep' in group 'dataengine.sources'", "expected MODULE:ATTR")
