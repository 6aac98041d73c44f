"""In-memory episodes written as a dataset folder that the loader and verify read like a build."""

from __future__ import annotations

import numpy as np
import pytest

from dataengine import open_dataset
from dataengine.episode_writer import write_episodes
from dataengine.errors import BuildError, InputError
from dataengine.sources.procedural import ProceduralSource
from dataengine.verify import verify_dataset


def _episodes(n=2):
    src = ProceduralSource(ProceduralSource.Params(frames=4, height=16, width=20, cameras=["front"]), "gen")
    return [src.episode(i, seed=i) for i in range(n)]


def test_written_episodes_load_and_verify(tmp_path):
    eps = _episodes()
    out = write_episodes(eps, tmp_path / "ds", "generated", description={"model": "test"})
    assert verify_dataset(out).ok
    items = list(open_dataset(out))
    assert [i["key"] for i in items] == [f"{e.episode_id}_front" for e in eps]
    assert np.array_equal(items[0]["rgb"].permute(0, 2, 3, 1).numpy(), eps[0].cameras[0].rgb)
    assert items[0]["split"] == "test" and not list(tmp_path.glob(".ds.*"))


def test_existing_output_is_refused_and_a_failure_leaves_nothing(tmp_path):
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds" / "x").write_text("mine")
    with pytest.raises(InputError, match="output exists"):
        write_episodes(_episodes(1), tmp_path / "ds", "g")
    bad = _episodes(1)
    bad[0].cameras[0].depth = np.zeros((2, 2), np.float32)        # wrong shape: refused
    with pytest.raises(BuildError, match="field 'depth' has shape"):
        write_episodes(bad, tmp_path / "other", "g")
    assert not (tmp_path / "other").exists() and not list(tmp_path.glob(".other.*"))
