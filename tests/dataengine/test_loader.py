import itertools
import json
import shutil
import warnings

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from dataengine import open_dataset
from dataengine.errors import FormatError, InputError, ShardError
from dataengine.loader import ShardRef, partition


def keys_of(ds, num_workers=0):
    if num_workers == 0:
        return [item["key"] for item in ds]
    dl = DataLoader(ds, batch_size=None, num_workers=num_workers)
    return [item["key"] for item in dl]


def all_keys(root):
    manifest = json.loads((root / "manifest.json").read_text())
    return sorted(k for s in manifest["shards"] for k in s["keys"])


def test_defaults_yield_every_sample_once_with_documented_fields(built_dataset):
    items = list(open_dataset(built_dataset))
    assert sorted(i["key"] for i in items) == all_keys(built_dataset)
    item = items[0]
    T = item["frame_index"].shape[0]
    assert T == 6
    assert item["rgb"].dtype == torch.uint8 and item["rgb"].shape == (T, 3, 24, 32)
    assert item["depth"].dtype == torch.float32 and item["depth"].shape == (T, 1, 24, 32)
    assert item["normal"].shape == (T, 3, 24, 32) and item["K"].shape == (3, 3)
    assert item["T_world_cam"].shape == (T, 4, 4) and item["action"].shape == (T, 7)
    assert {"segmentation", "instruction", "embodiment", "episode_id", "camera"} <= set(item)
    assert {i["split"] for i in items} == {"train", "val"}


def test_ee_pose_comes_per_frame_from_the_metadata(built_dataset):
    item = next(iter(open_dataset(built_dataset, clip_len=3, clip_start="random", seed=1, with_meta=True)))
    stored = np.asarray(json.loads(item["meta"])["ee_pose"], np.float32)[item["frame_index"].numpy()]
    assert item["ee_pose"].dtype == torch.float32 and item["ee_pose"].shape == (3, 4, 4)
    np.testing.assert_array_equal(item["ee_pose"].numpy(), stored)


@pytest.mark.parametrize("world_size, workers", [(1, 2), (2, 1), (2, 2), (3, 2), (5, 1)])
def test_exact_once_across_ranks_and_workers(built_dataset, world_size, workers):
    seen = []
    per_rank = []
    for rank in range(world_size):
        ds = open_dataset(built_dataset, shuffle=True, seed=3, rank=rank, world_size=world_size,
                          modalities=["rgb"])
        keys = keys_of(ds, workers)
        assert len(keys) == len(ds)
        per_rank.append(len(keys))
        seen += keys
    assert sorted(seen) == all_keys(built_dataset)
    assert max(per_rank) - min(per_rank) <= 1       # nobody starves


def test_exact_once_without_manifest_counts(built_dataset):
    shards = sorted(str(p) for p in (built_dataset / "shards").glob("*.tar"))
    for parts in (1, 3, len(shards) + 2):   # round-robin shards, or every-n-th sample
        seen = []
        for part in range(parts):
            ds = open_dataset(shards, modalities=["rgb"], rank=part, world_size=parts)
            seen += keys_of(ds)
        assert sorted(seen) == all_keys(built_dataset)


def test_partition_property_over_many_shapes():
    rng = np.random.default_rng(0)
    for _ in range(50):
        counts = rng.integers(0, 7, rng.integers(1, 6))
        refs = [ShardRef(f"s{i}", int(c)) for i, c in enumerate(counts)]
        parts = int(rng.integers(1, 9))
        got = [(r.url, j) for p in range(parts) for r, a, b in partition(refs, p, parts) for j in range(a, b)]
        assert sorted(got) == sorted((r.url, j) for r in refs for j in range(r.samples))


def test_shuffle_is_deterministic_per_seed_and_epoch(built_dataset):
    def order(seed, epoch):
        ds = open_dataset(built_dataset, shuffle=True, seed=seed, shuffle_buffer=4, modalities=["rgb"])
        ds.set_epoch(epoch)
        return keys_of(ds)
    assert order(1, 0) == order(1, 0)
    assert order(1, 0) != order(1, 1)
    assert sorted(order(1, 0)) == sorted(order(2, 5))


def test_frame_selection_resize_crop_and_intrinsics(built_dataset):
    base = next(iter(open_dataset(built_dataset)))
    item = next(iter(open_dataset(built_dataset, num_frames=3)))
    assert item["frame_index"].tolist() == [0, 2, 5] or item["frame_index"].tolist() == [0, 3, 5]
    item = next(iter(open_dataset(built_dataset, clip_len=2, frame_stride=2)))
    assert item["frame_index"].tolist() == [0, 2]
    assert torch.equal(item["rgb"][1], base["rgb"][2])
    item = next(iter(open_dataset(built_dataset, resize=(48, 64), crop=(40, 40))))
    assert item["rgb"].shape[-2:] == (40, 40) and item["depth"].shape[-2:] == (40, 40)
    K0, K = base["K"].double(), item["K"].double()
    # A pixel centre maps to the same ray before and after resize+crop.
    u0, v0 = 10.0, 7.0
    u1, v1 = (u0 + 0.5) * 2 - 0.5 - 12, (v0 + 0.5) * 2 - 0.5 - 4
    ray0 = [(u0 - K0[0, 2]) / K0[0, 0], (v0 - K0[1, 2]) / K0[1, 1]]
    ray1 = [(u1 - K[0, 2]) / K[0, 0], (v1 - K[1, 2]) / K[1, 1]]
    assert np.allclose(ray0, ray1, atol=1e-6)
    n = item["normal"].norm(dim=1)
    assert torch.all((n < 1e-3) | ((n - 1).abs() < 1e-4))


def test_modalities_subset_and_short_clip_error(built_dataset):
    item = next(iter(open_dataset(built_dataset, modalities=["depth"])))
    assert "depth" in item and "rgb" not in item and "normal" not in item
    with pytest.raises(FormatError, match="shorter than clip_len"):
        next(iter(open_dataset(built_dataset, clip_len=10)))


def test_pipe_and_brace_sources(built_dataset):
    shards = sorted((built_dataset / "shards").glob("*.tar"))
    item = next(iter(open_dataset(f"pipe:cat {shards[0]}")))
    assert item["rgb"].dtype == torch.uint8
    pattern = f"{shards[0].parent}/{{{','.join(p.stem for p in shards)}}}.tar"
    assert sorted(keys_of(open_dataset(pattern, modalities=["rgb"]))) == all_keys(built_dataset)
    with pytest.raises(InputError):
        open_dataset(built_dataset / "nope")


def test_corrupt_shard_raises_or_skips_and_counts(built_dataset, tmp_path):
    root = tmp_path / "copy"
    shutil.copytree(built_dataset, root)
    manifest = json.loads((root / "manifest.json").read_text())
    bad = root / manifest["shards"][0]["path"]
    bad.write_bytes(bad.read_bytes()[:3000])
    with pytest.raises(ShardError, match=bad.name):
        list(open_dataset(root))
    ds = open_dataset(root, on_error="skip")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        items = list(ds)
    lost = manifest["shards"][0]["samples"]          # nothing of the cut shard is complete
    assert len(ds.errors) == lost and all(bad.name in e for e in ds.errors)
    assert any(bad.name in str(w.message) for w in caught)
    assert len(items) + len(ds.errors) == 12         # every sample delivered or counted, once


def test_split_filter_and_default_collate(built_dataset):
    val = list(open_dataset(built_dataset, split="val"))
    assert val and all(i["split"] == "val" for i in val)
    batch = next(iter(DataLoader(open_dataset(built_dataset, modalities=["rgb", "depth"]), batch_size=4)))
    assert batch["rgb"].shape[:2] == (4, 6) and len(batch["key"]) == 4


def test_oversized_member_is_refused(tmp_path, monkeypatch):
    import io
    import tarfile

    from dataengine import shards

    path = tmp_path / "evil.tar"
    with tarfile.open(path, "w") as tar:
        info = tarfile.TarInfo("x.meta.json")
        info.size = 2048
        tar.addfile(info, io.BytesIO(b"{" * 2048))
    monkeypatch.setattr(shards, "MAX_MEMBER_BYTES", 1024)
    with pytest.raises(ShardError, match="limit"):
        list(open_dataset(str(path)))


def test_exact_once_with_shuffle_and_workers_many_epochs(built_dataset):
    ds = open_dataset(built_dataset, shuffle=True, modalities=["rgb"])
    for epoch in itertools.islice(itertools.count(), 3):
        ds.set_epoch(epoch)
        assert sorted(keys_of(ds, 2)) == all_keys(built_dataset)


def test_flow_members_reach_loader_items_and_follow_resize(tmp_path):
    from dataengine.build import build
    from dataengine.recipe import parse_recipe
    from tests.conftest import tiny_recipe

    flow = {"type": "flow", "params": {"estimator": "opencv_dis", "cache": False}}
    recipe = parse_recipe(tiny_recipe(annotators=[flow]))
    build(recipe, tmp_path / "ds", progress=False)
    item = next(iter(open_dataset(tmp_path / "ds")))
    T = item["rgb"].shape[0]
    assert item["flow"].shape == (T, 2, 24, 32) and item["flow_backward"].shape == (T, 2, 24, 32)
    assert item["flow_valid"].shape == (T, 1, 24, 32) and item["flow_valid"].dtype == torch.bool
    small = next(iter(open_dataset(tmp_path / "ds", resize=(12, 16))))
    assert small["flow_backward"].shape[-2:] == (12, 16)
    # Nearest-neighbour resampling picks a subset of the vectors, each scaled by the size ratio 1/2.
    big, got = item["flow"][:-1].abs().max(), small["flow"][:-1].abs().max()
    assert 0 < got <= 0.5 * big + 1e-6
