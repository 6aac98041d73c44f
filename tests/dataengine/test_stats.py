import numpy as np
import pytest

from dataengine.stats import depth_stats, merge_depth


def test_depth_stats_hand_case():
    depth = np.array([[0.0, 1.0], [1000.0, 2.0]], np.float32)   # 0 is invalid
    s = depth_stats(depth, depth > 0, "metric")
    assert (s["count"], s["invalid"], s["min"], s["max"]) == (3, 1, 1.0, 1000.0)
    # 1 m is edge 500 of 1e-3..1e3 (1000 log bins); 1 km falls in the closed last bin.
    assert s["hist"]["500"] == 1 and s["hist"]["999"] == 1 and sum(s["hist"].values()) == 3


def test_merge_depth_adds_counts_and_keeps_extremes():
    a = depth_stats(np.array([1.0, 2.0], np.float32), np.array([True, True]), "metric")
    b = depth_stats(np.array([0.0, 4.0], np.float32), np.array([False, True]), "metric")
    m = merge_depth(merge_depth(None, a), b)
    assert (m["count"], m["invalid"], m["min"], m["max"]) == (3, 1, 1.0, 4.0)
    assert sum(m["hist"].values()) == 3


@pytest.mark.parametrize("kind, high", [("metric", 2.5), ("relative", 1.0)])
def test_stats_from_levels_are_the_stats_of_the_stored_depth(kind, high):
    from dataengine import codecs
    from dataengine.stats import depth_stats_from_levels

    rng = np.random.default_rng(1)
    depth = rng.uniform(0.3, high, (3, 16, 20)).astype(np.float32)
    depth[0, :2] = 0.0                                  # invalid rows
    depth[1, 3, 4] = 1.0 if kind == "metric" else 0.5   # exactly on a bin edge
    valid = depth > 0
    offset, step = codecs.depth_quantisation(depth, valid, kind)
    q = codecs.depth_levels(depth, valid, offset, step)
    got = depth_stats_from_levels(codecs.level_counts(q), offset, step, kind)
    stored = np.where(q > 0, offset + (q.astype(np.float64) - 1) * step, 0.0)
    assert got == depth_stats(stored, q > 0, kind)
    assert got["invalid"] == 40 and got["count"] == depth.size - 40
    assert abs(got["min"] - depth[valid].min()) <= step / 2 + 1e-9


def test_level_counts_hand_case():
    from dataengine import codecs

    q = np.array([[[0, 1, 1], [65535, 1, 0]]], np.uint16)
    counts = codecs.level_counts(q)
    assert counts.shape == (65536,) and counts.dtype == np.int64
    assert (counts[0], counts[1], counts[65535], counts.sum()) == (2, 3, 1, 6)


def test_level_counts_exact_past_float32_counting():
    """calcHist counts in float32; clips of 2**24 pixels or more are counted exactly another way."""
    from dataengine import codecs

    q = np.zeros((1, 4096, 4097), np.uint16)      # 16.8 M pixels, all on one level
    q[0, 0, :3] = (7, 7, 65535)
    counts = codecs.level_counts(q)
    assert (counts[0], counts[7], counts[65535]) == (q.size - 3, 2, 1) and counts.sum() == q.size
