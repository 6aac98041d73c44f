"""Hostile manifests: named errors (exit 2) from the loader, verify and info; shard paths never
leave the dataset root; `info` never shows a traceback."""

from __future__ import annotations

import json

import pytest

from dataengine import open_dataset
from dataengine.errors import InputError

from . import craft


_cli = craft.run_cli


def _edit(m, path, value):
    """Set (or delete, value None) the field at a dotted path like 'shards.0.path'."""
    *parents, last = path.split(".")
    for p in parents:
        m = m[int(p)] if isinstance(m, list) else m[p]
    if value is None:
        del m[int(last) if isinstance(m, list) else last]
    elif isinstance(m, list):
        m[int(last)] = value
    else:
        m[last] = value


SHARD_CASES = [
    ("shards.0.path", "../outside.tar", "leaves the dataset root"),
    ("shards.0.path", "/etc/passwd.tar", "leaves the dataset root"),
    ("shards.0.path", "s3://bucket/x.tar", "leaves the dataset root"),
    ("shards.0.path", "shards/a/../../../x.tar", "leaves the dataset root"),
    ("shards.0.path", 7, "shards[0].path"),
    ("shards.0.path", "shards/x.json", "expected a relative path to a .tar"),
    ("shards.0.samples", "3", "shards[0].samples"),
    ("shards.0.samples", -1, "shards[0].samples"),
    ("shards.0.samples", True, "shards[0].samples"),
    ("shards.0.sha256", None, "shards[0].sha256"),
    ("shards.0.split", ["train"], "shards[0].split"),
    ("shards.0", "not an object", "shards[0] is not an object"),
    ("shards", None, "no 'shards' list"),
    ("shards", {"a": 1}, "no 'shards' list"),
]


@pytest.mark.parametrize("field,value,expected", SHARD_CASES, ids=[f"{c[0]}={c[1]!r}"[:40] for c in SHARD_CASES])
def test_bad_shard_entries_are_named_errors_everywhere(built_dataset, tmp_path, field, value, expected):
    root = craft.copy_dataset(built_dataset, tmp_path / "ds")
    m = craft.manifest(root)
    _edit(m, field, value)
    craft.write_manifest(root, m)
    with pytest.raises(InputError, match="manifest.json") as info:
        open_dataset(root)
    assert expected in str(info.value)
    for command in ("verify", "info"):
        proc = _cli(command, str(root))
        assert proc.returncode == 2 and proc.stderr.startswith("error:") and expected in proc.stderr
        assert "Traceback" not in proc.stderr


def test_symlinked_shard_leading_out_of_the_root_is_refused(built_dataset, tmp_path):
    root = craft.copy_dataset(built_dataset, tmp_path / "ds")
    entry = craft.manifest(root)["shards"][0]
    outside = tmp_path / "elsewhere.tar"
    (root / entry["path"]).rename(outside)
    (root / entry["path"]).symlink_to(outside)
    with pytest.raises(InputError, match="resolves outside the dataset root"):
        open_dataset(root)


@pytest.mark.parametrize("text,expected", [
    ("[" * 50_000 + "]" * 50_000, "levels deep"),
    ('{"shards": [], "totals": NaN}', "non-finite"),
    ("[1, 2, 3]", "no 'shards' list"),
    ('{"shards": [', "not valid JSON"),
    ("\xff\xfe", "not valid JSON"),
])
def test_unparsable_manifests(built_dataset, tmp_path, text, expected):
    root = craft.copy_dataset(built_dataset, tmp_path / "ds")
    (root / "manifest.json").write_bytes(text.encode("latin-1"))
    with pytest.raises(InputError, match=expected):
        open_dataset(root)
    proc = _cli("info", str(root))
    assert proc.returncode == 2 and expected in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("field,value,expected", [
    ("totals", None, "'totals'"),
    ("totals.samples", "12", "'totals.samples'"),
    ("splits.train", "8", "'splits.train'"),
    ("depth.metric.min", "0", "'depth.metric'"),
    ("depth.metric.quantiles", [1], "'depth.metric.quantiles'"),
    ("seed", 1.5, "'seed'"),
    ("recipe", None, "'recipe'"),
])
def test_info_names_a_bad_summary_field(built_dataset, tmp_path, field, value, expected):
    root = craft.copy_dataset(built_dataset, tmp_path / "ds")
    m = craft.manifest(root)
    _edit(m, field, value)
    craft.write_manifest(root, m)
    proc = _cli("info", str(root))
    assert proc.returncode == 2 and expected in proc.stderr and "Traceback" not in proc.stderr
    assert len(list(open_dataset(root))) == 12     # the loader needs only the shard list


def test_info_prints_a_dataset_without_valid_depth(built_dataset, tmp_path):
    root = craft.copy_dataset(built_dataset, tmp_path / "ds")
    m = craft.manifest(root)
    m["depth"]["metric"].update(count=0, min=None, max=None)
    m["depth"]["metric"].pop("quantiles", None)
    craft.write_manifest(root, m)
    proc = _cli("info", str(root))
    assert proc.returncode == 0 and "min n/a" in proc.stdout, proc.stderr
    assert json.loads(_cli("info", str(root), "--json").stdout)["depth"]["metric"]["min"] is None
