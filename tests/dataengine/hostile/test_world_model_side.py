"""Data-engine inputs the world-model side feeds on (issue 32): non-finite or negative depth and
non-unit normals (the loader and `verify` share one check), duplicate sample keys, a shard cut at a
sample boundary under `inspect --save`, and recipes whose limits only fail together. Every dataset
is crafted here from the real 12-sample build (tests/conftest.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from torch.utils.data import DataLoader

from dataengine import codecs, open_dataset
from dataengine.errors import FormatError, RecipeError
from dataengine.format import decode_sample
from dataengine.recipe import parse_recipe
from tests.conftest import tiny_recipe, write_recipe

from . import craft


def _depth_npy(edit):
    """A `change` storing the sample's depth as float32 .npy, edited by edit(depth) in place."""
    def change(key, members):
        dec = decode_sample(members, "craft", key=key)
        depth = dec["depth"].copy()
        edit(depth)
        meta = json.loads(members["meta.json"])
        meta["members"]["depth"] = "depth.npy"
        kept = {k: v for k, v in members.items() if k != "depth.png"}
        return key, {**kept, "depth.npy": codecs.encode_npy(depth.astype(np.float32)),
                     "meta.json": json.dumps(meta).encode()}
    return change


def _set(value):
    def edit(depth):
        depth[1, 2, 3] = value          # one pixel of frame 1
    return edit


def _negative_offset(key, members):
    """A quantised depth PNG whose (finite) offset puts metric depth below zero."""
    meta = json.loads(members["meta.json"])
    meta["depth"]["offset"] = -50.0
    return key, {**members, "meta.json": json.dumps(meta).encode()}


def _normals_all_q0(key, members):
    """normal.png holding q = 0 everywhere: vectors (-1, -1, -1), of length sqrt(3)."""
    meta = json.loads(members["meta.json"])
    T, H, W = meta["num_frames"], meta["height"], meta["width"]
    return key, {**members, "normal.png": codecs.encode_png(np.zeros((T, H, W, 3), np.uint16))}


def _flow_npy_with_nan(key, members):
    """A float32 forward-flow member (as stored when flow does not fit 16-bit PNGs) with a NaN."""
    meta = json.loads(members["meta.json"])
    T, H, W = meta["num_frames"], meta["height"], meta["width"]
    flow = np.zeros((T, H, W, 2), np.float32)
    flow[2, 0, 0, 1] = np.nan
    meta["members"]["flow"] = "flow.npy"
    return key, {**members, "flow.npy": codecs.encode_npy(flow), "meta.json": json.dumps(meta).encode()}


VALUE_CASES = [
    ("depth-plus-inf", _depth_npy(_set(np.inf)), "depth has 1 non-finite or negative values (first in frame 1)"),
    ("depth-minus-inf", _depth_npy(_set(-np.inf)), "depth has 1 non-finite"),
    ("depth-nan", _depth_npy(_set(np.nan)), "depth has 1 non-finite"),
    ("depth-negative", _depth_npy(_set(-0.5)), "depth has 1 non-finite or negative"),
    ("depth-all-inf", _depth_npy(lambda d: d.fill(np.inf)), "non-finite or negative values (first in frame 0)"),
    ("depth-png-negative-offset", _negative_offset, "non-finite or negative"),
    ("normals-not-unit", _normals_all_q0, "normals has"),
    ("flow-nan", _flow_npy_with_nan, "flow has 1 non-finite values (first in frame 2)"),
]


@pytest.fixture
def hostile(built_dataset, tmp_path):
    def make(change, index: int = 0, sample: int = 0):
        root = tmp_path / "ds"
        if not root.exists():
            craft.copy_dataset(built_dataset, root)
        return root, *craft.rewrite_shard(root, change, index, sample)
    return make


@pytest.mark.parametrize("change,expected", [c[1:] for c in VALUE_CASES], ids=[c[0] for c in VALUE_CASES])
def test_loader_refuses_exactly_the_samples_verify_calls_bad(hostile, change, expected):
    root, shard, key = hostile(change)
    with pytest.raises(FormatError) as info:
        list(open_dataset(root))
    msg = str(info.value)
    assert shard.name in msg and repr(key) in msg and expected in msg, msg
    ds = open_dataset(root, on_error="skip")
    with pytest.warns(RuntimeWarning):
        items = list(ds)
    assert len(items) == 11 and key not in {x["key"] for x in items}
    assert ds.errors == [msg]
    proc = craft.run_cli("verify", str(root), "--quiet")
    # one shared check: verify's problem line is the loader's error, word for word
    assert proc.returncode == 1 and msg.split(": ", 1)[1].split(": ", 1)[1] in proc.stdout, proc.stdout


def test_inspect_and_export_refuse_the_same_samples(hostile, tmp_path):
    root, shard, key = hostile(_depth_npy(_set(np.inf)))
    rec = craft.run_cli("inspect", str(root), "--keys", key, "--save", str(tmp_path / "x.rrd"))
    mcap = craft.run_cli("export", str(root), "--to", "mcap", str(tmp_path / "x.mcap"))
    for proc in (rec, mcap):
        assert proc.returncode == 2 and shard.name in proc.stderr and "depth has 1 non-finite" in proc.stderr
    assert not (tmp_path / "x.rrd").exists() and not (tmp_path / "x.mcap").exists()


def test_depth_zero_where_invalid_loads_and_verifies(hostile):
    """The engine's own convention (0 = invalid metric depth) is no error for either reader."""
    root, _, key = hostile(_depth_npy(lambda d: d[:, :4].fill(0.0)))
    item = next(x for x in open_dataset(root) if x["key"] == key)
    assert (item["depth"][:, 0, :4] == 0).all() and np.isfinite(item["depth"].numpy()).all()
    assert craft.run_cli("verify", str(root), "--quiet").returncode == 0


def test_built_dataset_passes_the_shared_check(built_dataset):
    items = list(open_dataset(built_dataset))
    assert len(items) == 12
    assert all(np.isfinite(x["depth"].numpy()).all() and (x["depth"] >= 0).all() for x in items)
    assert craft.run_cli("verify", str(built_dataset), "--quiet").returncode == 0


# -- duplicate sample keys ---------------------------------------------------------------------------


def _rename_to(new_key):
    def change(key, members):
        meta = json.loads(members["meta.json"])
        meta["key"] = new_key
        return new_key, {**members, "meta.json": json.dumps(meta).encode()}
    return change


def _first_key(root, index=0):
    return craft.manifest(root)["shards"][index]["keys"][0]


def _duplicate(hostile, built_dataset, where: str):
    """The dataset with shard 0's first key stored again: in shard 0 (its sample 2) or shard 1."""
    root = hostile(lambda k, m: (k, m))[0]
    key = _first_key(root)
    _, shard, _ = hostile(_rename_to(key), *((0, 2) if where == "same-shard" else (1, 0)))
    return root, shard, key


@pytest.mark.parametrize("where", ["same-shard", "other-shard"])
@pytest.mark.parametrize("keys_listed", [True, False], ids=["manifest-keys", "no-manifest-keys"])
def test_duplicate_key_is_refused_by_name_or_skipped_and_recorded(hostile, built_dataset, where, keys_listed):
    root, shard, key = _duplicate(hostile, built_dataset, where)
    if not keys_listed:                     # an older manifest: found while reading instead
        m = craft.manifest(root)
        for entry in m["shards"]:
            entry.pop("keys")
        craft.write_manifest(root, m)
    with pytest.raises(FormatError, match="duplicate sample key") as info:
        list(open_dataset(root))
    assert shard.name in str(info.value) and repr(key) in str(info.value)
    ds = open_dataset(root, on_error="skip")
    with pytest.warns(RuntimeWarning):
        keys = [x["key"] for x in ds]
    assert len(keys) == 11 and len(set(keys)) == 11 and keys.count(key) == 1
    assert len(ds.errors) == 1 and "duplicate sample key" in ds.errors[0]
    proc = craft.run_cli("verify", str(root), "--quiet")
    assert proc.returncode == 1 and "duplicate key" in proc.stdout


def test_duplicate_key_across_dataloader_workers_is_delivered_once(hostile, built_dataset):
    """Two workers read the two occurrences: the manifest decides which one is the sample."""
    root, shard, key = _duplicate(hostile, built_dataset, "other-shard")
    ds = open_dataset(root, on_error="skip", modalities=["rgb"])
    keys = [x["key"] for x in DataLoader(ds, batch_size=None, num_workers=2)]
    assert sorted(keys) == sorted(set(keys)) and len(keys) == 11
    assert len(ds.errors) == 1 and shard.name in ds.errors[0]


# -- inspect --save of a shard cut at a sample boundary --------------------------------------------------


def test_inspect_save_of_a_short_shard_is_an_error_naming_it_and_saves_nothing(built_dataset, tmp_path):
    root = craft.copy_dataset(built_dataset, tmp_path / "ds")
    shard = root / craft.manifest(root)["shards"][2]["path"]   # 3 samples, after 4 whole ones
    craft.write_tar(shard, craft.read_samples(shard)[:-1])      # a valid tar, one sample short
    out = tmp_path / "rec" / "out.rrd"
    proc = craft.run_cli("inspect", str(root), "--samples", "12", "--save", str(out))
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert f"{shard.name}: shard ends after 2 samples, the manifest lists 3" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists() and list(out.parent.iterdir()) == []   # no partial recording, no temporary
    ok = craft.run_cli("inspect", str(root), "--samples", "4", "--save", str(out))   # before the cut
    assert ok.returncode == 0 and out.stat().st_size > 0


# -- recipes whose limits only fail together ------------------------------------------------------------


@pytest.mark.parametrize("source,expected", [
    ({"type": "procedural", "episodes": 2, "params": {"frames": 1000, "height": 2048, "width": 2048,
                                                      "cameras": ["front", "left", "right", "overhead"]}},
     "1000 frames of 2048x2048 x 4 camera(s) x 20 bytes a pixel (RGB, depth, normals) is 312.5 GiB"),
    ({"type": "video", "params": {"paths": ["x.mp4"], "num_frames": 10_000, "resize": [4096, 4096]}},
     "10000 frames of 4096x4096 x 1 camera(s)"),
    ({"type": "pybullet", "episodes": 1, "params": {"max_frames": 1000, "height": 1024, "width": 1024,
                                                    "cameras": ["front", "wrist"]}},
     "is 39.1 GiB per episode"),
])
def test_recipe_within_each_limit_but_not_together_is_refused_up_front(tmp_path, source, expected):
    recipe = tiny_recipe(sources=[{"name": "s", **source}])
    with pytest.raises(RecipeError, match="more than the 4 GiB an episode may take") as info:
        parse_recipe(recipe, "big.yaml")
    assert str(info.value).startswith("big.yaml: sources[0].params: ") and expected in str(info.value)
    out = tmp_path / "out"
    proc = craft.run_cli("build", str(write_recipe(tmp_path / "big.yaml", recipe)), "--out", str(out))
    assert proc.returncode == 2 and "GiB per episode" in proc.stderr and not out.exists()


def test_over_budget_build_exits_2_under_a_memory_limit(tmp_path):
    """The real CLI in a fresh process under RLIMIT_AS (2 GiB): refused before anything is allocated."""
    from .test_recipes import cli

    params = {"frames": 1000, "height": 2048, "width": 2048, "cameras": ["front", "left", "right", "overhead"]}
    recipe = write_recipe(tmp_path / "big.yaml",
                          tiny_recipe(sources=[{"name": "s", "type": "procedural", "episodes": 2, "params": params}]))
    proc = cli("build", recipe, "--out", tmp_path / "out", bounded=True)
    assert proc.returncode == 2 and "312.5 GiB per episode" in proc.stderr, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and not (tmp_path / "out").exists()


def test_flow_counts_in_the_episode_budget():
    params = {"frames": 200, "height": 1024, "width": 1024, "cameras": ["front"]}   # 3.9 GiB RGB-DN
    parse_recipe(tiny_recipe(sources=[{"name": "s", "type": "procedural", "episodes": 1, "params": params}]))
    with pytest.raises(RecipeError, match=r"37 bytes a pixel \(RGB, depth, normals, flow\)"):
        parse_recipe(tiny_recipe(sources=[{"name": "s", "type": "procedural", "episodes": 1, "params": params}],
                                 annotators=[{"type": "flow", "params": {"estimator": "opencv_dis"}}]))
