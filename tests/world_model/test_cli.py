"""`world-model reconstruct` end to end on a dataset built with the real pipeline (procedural source:
exact metric depth and normals, so refined depth must stay close to the stored depth)."""

import json

import numpy as np
import pytest

from world_model.common import metrics as M
from world_model.cli import main
from world_model.reconstruct.pointcloud import read_ply


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    from dataengine.build import build
    from dataengine.recipe import parse_recipe
    from tests.conftest import tiny_recipe

    out = tmp_path_factory.mktemp("wm") / "tiny"
    build(parse_recipe(tiny_recipe()), out, progress=False)
    return out


def test_reconstruct_dataset_writes_depth_ply_and_rrd(dataset, tmp_path, capsys):
    from dataengine import open_dataset

    out = tmp_path / "rec"
    rrd = tmp_path / "clip.rrd"
    assert main(["reconstruct", str(dataset), "--out", str(out), "--samples", "2",
                 "--rrd", str(rrd)]) == 0
    err = capsys.readouterr().err
    assert "reconstruct" in err and "2/2" in err and ("clip/s" in err or "s/clip" in err)  # rate
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]    # no temporary files left
    summary = json.loads((out / "summary.json").read_text())["clips"]
    assert len(summary) == 2
    items = {it["key"]: it for it in open_dataset(dataset, modalities=["depth"])}
    for key, info in summary.items():
        depth = np.load(out / key / "depth.npy")
        gt = items[key]["depth"].numpy()[:, 0]
        assert depth.shape == gt.shape == (info["frames"], info["height"], info["width"])
        ok = gt > 0
        assert M.abs_rel(depth[ok], gt[ok]) < 0.02
        plys = sorted((out / key).glob("frame_*.ply"))
        assert len(plys) == info["frames"]
        pts, cols = read_ply(plys[0])
        assert pts.shape == (int(ok[0].sum()), 3) and cols.dtype == np.uint8
    assert rrd.stat().st_size > 0


def test_reconstruct_single_tar_and_keys(dataset, tmp_path):
    shard = sorted((dataset / "shards").rglob("*.tar"))[0]
    from dataengine import open_dataset

    key = next(iter(open_dataset(shard, modalities=["depth"])))["key"]
    out = tmp_path / "one"
    assert main(["reconstruct", str(shard), "--out", str(out), "--keys", key, "--no-ply"]) == 0
    assert (out / key / "depth.npy").exists() and not list((out / key).glob("*.ply"))


def test_reconstruct_with_worker_processes_matches_in_process(dataset, tmp_path):
    runs = {}
    for workers in ("0", "2"):
        out = tmp_path / f"w{workers}"
        assert main(["reconstruct", str(dataset), "--out", str(out), "--samples", "3", "--no-ply",
                     "--workers", workers]) == 0
        runs[workers] = json.loads((out / "summary.json").read_text())["clips"]
    assert list(runs["0"]) == list(runs["2"]) and len(runs["0"]) == 3    # same clips, same order
    for key in runs["0"]:
        a = np.load(tmp_path / "w0" / key / "depth.npy")
        b = np.load(tmp_path / "w2" / key / "depth.npy")
        assert np.array_equal(a, b)


def test_reconstruct_on_the_torch_backend_matches_numpy(dataset, tmp_path):
    shard = sorted((dataset / "shards").rglob("*.tar"))[0]
    from dataengine import open_dataset

    key = next(iter(open_dataset(shard, modalities=["depth"])))["key"]
    outs = {}
    for name, extra in (("numpy", []), ("torch", ["--device", "cpu"])):
        out = tmp_path / name
        assert main(["reconstruct", str(shard), "--out", str(out), "--keys", key, "--no-ply",
                     *extra]) == 0
        outs[name] = np.load(out / key / "depth.npy")
    assert np.allclose(outs["torch"], outs["numpy"], rtol=1e-5)


@pytest.mark.parametrize("argv, message", [
    (["/does/not/exist"], "no such dataset"),
    (["{ds}", "--device", "nosuchdevice"], "--device nosuchdevice"),
    (["{ds}", "--keys", "nope"], "no sample with key"),
    (["{ds}", "--preset", "nope"], "unknown preset"),
    (["{ds}", "--samples", "0"], "--samples"),
    (["{ds}", "--workers", "-1"], "--workers"),
])
def test_bad_input_exits_2(dataset, tmp_path, capsys, argv, message):
    argv = [a.replace("{ds}", str(dataset)) for a in argv]
    assert main(["reconstruct", *argv, "--out", str(tmp_path / "o")]) == 2
    assert message in capsys.readouterr().err


def test_reconstruct_pybullet_dataset_uses_valid_mask_and_stored_flow(tmp_path):
    # A real PyBullet build with exact flow: pixels the source marks untrusted (robot normals it
    # could not compute) stay out of the solve, and the stored backward flow drives consistency.
    pytest.importorskip("pybullet")
    from dataengine import open_dataset
    from dataengine.build import build
    from dataengine.recipe import parse_recipe

    recipe = {"name": "pbflow", "seed": 0, "splits": {"train": 1.0},
              "sources": [{"name": "panda", "type": "pybullet", "episodes": 1,
                           "params": {"tasks": ["pick_and_place"], "cameras": ["front"],
                                      "height": 48, "width": 64, "max_frames": 4, "flow": True}}],
              "shards": {"max_samples": 4, "episodes_per_task": 1}, "executor": {"workers": 0}}
    build(parse_recipe(recipe), tmp_path / "ds", progress=False)
    item = next(iter(open_dataset(tmp_path / "ds")))
    assert "flow_backward" in item and "valid" in item
    valid = item["valid"].numpy()[:, 0].astype(bool)
    assert (~valid).any()                       # the fixture must have untrusted pixels to test
    assert main(["reconstruct", str(tmp_path / "ds"), "--out", str(tmp_path / "rec"), "--no-ply"]) == 0
    depth = np.load(tmp_path / "rec" / str(item["key"]) / "depth.npy")
    summary = json.loads((tmp_path / "rec" / "summary.json").read_text())
    assert summary["clips"][str(item["key"])]["flow"] == "stored_backward"
    gt = item["depth"].numpy()[:, 0]
    assert np.all(depth[~valid] == 0) and np.all(depth[valid] > 0)
    assert M.abs_rel(depth[valid], gt[valid]) < 0.05
