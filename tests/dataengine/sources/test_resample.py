"""Frame resampling by time: the nearest frame per target, without a T x N matrix."""

from __future__ import annotations

import numpy as np

from dataengine.sources.resample import nearest_indices


def test_nearest_indices_by_hand():
    times = np.array([0.0, 0.1, 0.2, 0.35, 0.5])
    # 0.05 is a tie between 0.0 and 0.1: the earlier frame wins; 0.3 is nearer 0.35
    assert nearest_indices(times, np.array([0.0, 0.05, 0.3, 0.9])).tolist() == [0, 0, 3, 4]


def test_nearest_indices_matches_the_dense_argmin():
    rng = np.random.default_rng(0)
    for trial in range(300):
        T = int(rng.integers(1, 30))
        times = rng.choice(np.arange(0, 5, 0.25), T) if trial % 2 else rng.random(T) * 3
        if trial % 3:
            times = np.sort(times)              # usually sorted; duplicates and disorder too
        targets = np.arange(0, 3.2, rng.choice([0.1, 0.125, 0.25, 1 / 3]))
        dense = np.abs(times[None] - targets[:, None]).argmin(1)
        assert np.array_equal(nearest_indices(times, targets), dense), trial


def test_long_clip_at_a_high_rate_stays_small():
    times = np.arange(600 * 30) / 30.0         # 10 minutes at 30 fps
    targets = np.arange(0, 600, 1 / 1000)       # resampled to 1000 fps: 600k targets
    idx = nearest_indices(times, targets)       # the dense matrix would be 10^10 float64
    assert idx.shape == (600_000,) and idx[-1] == len(times) - 1
