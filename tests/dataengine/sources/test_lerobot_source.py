"""The `lerobot` source: export a built dataset to LeRobot v3, read it back as episodes, and build a
dataset from it with a recipe (the "annotate an existing LeRobot dataset" path)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from dataengine import cli
from dataengine.errors import InputError
from dataengine.loader import open_dataset
from dataengine.sources import make_source


@pytest.fixture(scope="module")
def exported(built_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("lr") / "tiny"
    assert cli.main(["export", str(built_dataset), "--to", "lerobot", str(out)]) == 0
    return out


def _stored(built_dataset):
    by_ep: dict[str, dict] = {}
    for item in open_dataset(built_dataset):
        by_ep.setdefault(item["episode_id"], {})[item["camera"]] = item
    return list(by_ep.values())  # stored order = export order


def test_round_trip_matches_the_dataset(built_dataset, exported):
    src = make_source("lerobot", "lr", {"root": str(exported)})
    stored = _stored(built_dataset)
    assert src.num_episodes() == len(stored) == 6
    for index in (0, 5):
        ep = src.episode(index, seed=0)
        ep.check()
        cams = stored[index]
        assert [c.name for c in ep.cameras] == ["front", "left"]
        assert ep.instruction == cams["front"]["instruction"]
        np.testing.assert_allclose(ep.action, cams["front"]["action"].numpy())
        for cam in ep.cameras:
            want = cams[cam.name]
            np.testing.assert_array_equal(cam.depth, want["depth"][:, 0].numpy())
            np.testing.assert_array_equal(cam.normal, want["normal"].permute(0, 2, 3, 1).numpy())
            np.testing.assert_allclose(cam.K, want["K"].numpy(), rtol=1e-6)
            np.testing.assert_allclose(cam.T_world_cam, want["T_world_cam"].numpy(), atol=1e-6)
            rgb_err = np.abs(cam.rgb.astype(int) - want["rgb"].permute(0, 2, 3, 1).numpy()).mean()
            assert rgb_err < 6  # H.264 CRF 18 on tiny synthetic frames
            assert cam.segmentation_labels[1] == "table"


def test_foreign_dataset_without_geometry_gets_a_guessed_K(exported, tmp_path):
    """A LeRobot dataset with only video: K from fov_deg (recorded), identity poses, no depth."""
    import shutil

    import pyarrow.parquet as pq

    root = tmp_path / "plain"
    shutil.copytree(exported, root)
    info = json.loads((root / "meta/info.json").read_text())
    keep = [k for k in info["features"] if not k.startswith(("observation.depth", "observation.normal",
                                                              "observation.K", "observation.T_"))]
    info["features"] = {k: info["features"][k] for k in keep}
    (root / "meta/info.json").write_text(json.dumps(info))
    path = root / "data/chunk-000/file-000.parquet"
    table = pq.read_table(path)
    pq.write_table(table.select([c for c in table.column_names if c in keep]), path)
    ep = make_source("lerobot", "plain", {"root": str(root), "cameras": ["left"],
                                          "fov_deg": 50}).episode(1, 0)
    ep.check()
    cam = ep.cameras[0]
    assert cam.depth is None and cam.provenance["K"]["name"] == "fov_guess"
    np.testing.assert_array_equal(cam.T_world_cam[0], np.eye(4))


def test_recipe_builds_from_a_lerobot_folder(exported, tmp_path):
    recipe = {"name": "from_lerobot", "seed": 1,
              "sources": [{"name": "lr", "type": "lerobot", "params": {"root": str(exported)}}],
              "shards": {"max_samples": 4, "episodes_per_task": 3}, "executor": {"workers": 0}}
    path = tmp_path / "r.yaml"
    path.write_text(yaml.safe_dump(recipe))
    out = tmp_path / "built"
    assert cli.main(["build", str(path), "--out", str(out), "--quiet"]) == 0
    items = list(open_dataset(out))
    assert len(items) == 12 and {i["episode_id"] for i in items} == {f"lr-{i:06d}" for i in range(6)}
    assert cli.main(["verify", str(out), "--quiet"]) == 0


def test_bad_folder_is_bad_input(tmp_path):
    with pytest.raises(InputError, match="info.json"):
        make_source("lerobot", "x", {"root": str(tmp_path)}).episode(0, 0)
