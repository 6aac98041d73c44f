import json
import shutil
import subprocess
import sys

import pytest

from dataengine.verify import verify_dataset


@pytest.fixture
def dataset_copy(built_dataset, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(built_dataset, dst)   # also checks that a moved folder still verifies
    return dst


def _cli_verify(path):
    return subprocess.run([sys.executable, "-m", "dataengine.cli", "verify", str(path), "--quiet"],
                          capture_output=True, text=True)


def test_clean_dataset_verifies(dataset_copy):
    report = verify_dataset(dataset_copy)
    assert report.ok and report.samples == 12
    proc = _cli_verify(dataset_copy)
    assert proc.returncode == 0 and "OK" in proc.stdout


def _first_shard(root):
    manifest = json.loads((root / "manifest.json").read_text())
    return root / manifest["shards"][0]["path"], manifest["shards"][0]["path"]


def test_flipped_byte_is_reported_by_shard_name(dataset_copy):
    shard, rel = _first_shard(dataset_copy)
    data = bytearray(shard.read_bytes())
    data[2000] ^= 0xFF   # inside the first sample's data
    shard.write_bytes(bytes(data))
    report = verify_dataset(dataset_copy)
    assert not report.ok
    assert any(rel in p and "sha256" in p for p in report.problems)
    proc = _cli_verify(dataset_copy)
    assert proc.returncode == 1 and rel in proc.stdout


def test_truncated_shard_is_reported(dataset_copy):
    shard, rel = _first_shard(dataset_copy)
    shard.write_bytes(shard.read_bytes()[: shard.stat().st_size // 2])
    report = verify_dataset(dataset_copy)
    assert any(rel in p and "truncated" in p for p in report.problems)
    assert _cli_verify(dataset_copy).returncode == 1


def test_missing_dataset_is_bad_input(tmp_path):
    proc = _cli_verify(tmp_path / "nothing")
    assert proc.returncode == 2 and "manifest" in proc.stderr
