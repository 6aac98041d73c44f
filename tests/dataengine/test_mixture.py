"""Weighted mixtures: sampling rates, determinism, members repeating, workers, bad weights."""

from __future__ import annotations

from collections import Counter

import pytest
from torch.utils.data import DataLoader

from dataengine import open_dataset
from dataengine.mixture import open_mixture


def _mix(ds, weights, seed=0, length=None):
    members = [open_dataset(ds, split="train", modalities=["rgb"]), open_dataset(ds, split="val", modalities=["rgb"])]
    return open_mixture(members, weights, seed=seed, length=length)


def test_rates_follow_the_weights_and_small_members_repeat(built_dataset):
    mix = _mix(built_dataset, [1, 3], length=400)
    counts = Counter(item["mixture_member"] for item in mix)
    assert sum(counts.values()) == 400 and 0.68 < counts[1] / 400 < 0.82     # 3:1, binomial spread
    val = [item["key"] for item in mix if item["mixture_member"] == 1]
    assert len(val) > len(set(val))                                             # the val split repeats


def test_deterministic_per_seed_and_epoch(built_dataset):
    keys = lambda m: [i["key"] for i in m]   # noqa: E731
    a, b = _mix(built_dataset, [1, 1], seed=3), _mix(built_dataset, [1, 1], seed=3)
    assert keys(a) == keys(b)
    a.set_epoch(1)
    assert keys(a) != keys(b)


def test_workers_share_an_epoch_without_overlap_in_draw_counts(built_dataset):
    mix = _mix(built_dataset, [1, 1], length=40)
    items = list(DataLoader(mix, batch_size=None, num_workers=2))
    assert len(items) == 40


@pytest.mark.parametrize("weights", [[1], [-1, 1], [0, 0], [float("nan"), 1]])
def test_bad_weights_are_named(built_dataset, weights):
    with pytest.raises(ValueError, match="weight"):
        _mix(built_dataset, weights)
