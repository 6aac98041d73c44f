"""Hostile metadata and killed runs against `dataengine export` (lerobot and mcap).

Shards are crafted from a dataset built by the real pipeline: every sample is read back with the
real reader, its meta.json rewritten, and the samples written to one tar with Python's tarfile,
with a manifest.json that matches it (sizes and sha256), so the export reads them like any build.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import signal
import subprocess
import sys
import tarfile
import time
from pathlib import Path

import pytest

pytest.importorskip("pyarrow")
pytest.importorskip("foxglove")

import pyarrow.parquet as pq

from dataengine import cli
from dataengine.build import build
from dataengine.loader import resolve_shards
from dataengine.recipe import parse_recipe
from dataengine.shards import iter_tar_samples
from tests.conftest import tiny_recipe


def craft(src: Path, dst: Path, mutate, rename=lambda key: key) -> Path:
    """A dataset folder `dst` holding `src`'s samples with meta.json replaced by mutate(meta)."""
    (dst / "shards").mkdir(parents=True)
    tar_path, keys = dst / "shards" / "hostile-000.tar", []
    with tarfile.open(tar_path, "w", format=tarfile.GNU_FORMAT) as tar:
        for ref in resolve_shards(src):
            for key, members in iter_tar_samples(ref.url):
                meta = mutate(json.loads(members["meta.json"]))
                key = meta["key"] = rename(key)   # the reader checks that the two agree
                members["meta.json"] = json.dumps(meta).encode()
                for suffix, data in sorted(members.items()):
                    info = tarfile.TarInfo(f"{key}.{suffix}")
                    info.size = len(data)
                    tar.addfile(info, io.BytesIO(data))
                keys.append(key)
    data = tar_path.read_bytes()
    manifest = json.loads((src / "manifest.json").read_text())
    manifest["shards"] = [{"path": "shards/hostile-000.tar", "samples": len(keys), "bytes": len(data),
                           "sha256": hashlib.sha256(data).hexdigest(), "keys": keys, "split": "train"}]
    manifest["totals"].update(samples=len(keys), shards=1, bytes=len(data))
    (dst / "manifest.json").write_text(json.dumps(manifest))
    return dst


def on_camera(camera: str, value):
    """A mutation setting field 'camera' to `value` on every sample of `camera`."""
    return lambda meta: {**meta, "camera": value} if meta["camera"] == camera else meta


def tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def export(data: Path, to: str, out: Path, capsys) -> tuple[int, str]:
    rc = cli.main(["export", str(data), "--to", to, str(out)])
    return rc, capsys.readouterr().err


def target(tmp_path: Path, to: str) -> Path:
    """The output two new folders deep, so that a failed export must also remove those."""
    return tmp_path / "a" / "b" / ("out.mcap" if to == "mcap" else "out")


BAD_CAMERAS = {
    "traversal": "../../../../../evil",
    "absolute": "/tmp/evil_absolute_camera",
    "separator": "front/../../x",
    "nul": "fr\x00ont",
    "long": "c" * 300,
    "dot": "..",
    "hidden": ".front",
    "space": "front cam",
}   # empty and non-string names: refused by the sample reader itself (meta_check)


@pytest.mark.parametrize("to", ["lerobot", "mcap"])
@pytest.mark.parametrize("case", sorted(BAD_CAMERAS))
def test_hostile_camera_name_is_refused_and_nothing_is_written(built_dataset, tmp_path, capsys, to, case):
    data = craft(built_dataset, tmp_path / "data", on_camera("left", BAD_CAMERAS[case]))
    before = tree(tmp_path)
    rc, err = export(data, to, target(tmp_path, to), capsys)
    assert rc == 2, err
    assert "field 'camera'" in err and "proc-000000_left" in err and "cannot be used in a file name" in err
    assert tree(tmp_path) == before   # no output, no temporary, not even the folders a/b
    assert not Path("/tmp/evil_absolute_camera").exists()


@pytest.mark.parametrize("to", ["lerobot", "mcap"])
def test_camera_twice_in_an_episode_is_refused(built_dataset, tmp_path, capsys, to):
    data = craft(built_dataset, tmp_path / "data", on_camera("left", "front"))
    before = tree(tmp_path)
    rc, err = export(data, to, target(tmp_path, to), capsys)
    assert rc == 2 and "has a camera twice" in err and "proc-000000" in err
    assert tree(tmp_path) == before


HOSTILE_TEXT = ["../../../../evil", "/etc/evil", "a/b\x00c", "e" * 5000]


@pytest.mark.parametrize("to", ["lerobot", "mcap"])
def test_hostile_episode_id_instruction_and_key_stay_data(built_dataset, tmp_path, capsys, to):
    """Episode ids, instructions and sample keys never become paths: they are exported verbatim
    as data and nothing appears outside the output."""
    counter = iter(range(1000))

    def mutate(meta):
        text = HOSTILE_TEXT[int(meta["episode_id"][-1]) % len(HOSTILE_TEXT)]
        return {**meta, "episode_id": text + meta["episode_id"], "instruction": text}

    data = craft(built_dataset, tmp_path / "data", mutate,
                 rename=lambda key: f"../../../evil{next(counter)}/{key}")
    out = target(tmp_path, to)
    before = tree(tmp_path)
    rc, err = export(data, to, out, capsys)
    assert rc == 0, err
    assert {p for p in tree(tmp_path) - before if not p.startswith("a/b/out")} == {"a", "a/b"}
    if to == "lerobot":
        ids = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet")["dataengine/episode_id"]
        assert ids.to_pylist()[0] == "../../../../evilproc-000000"
        tasks = pq.read_table(out / "meta/tasks.parquet")["task"].to_pylist()
        assert set(tasks) == set(HOSTILE_TEXT)


# -- killed runs ------------------------------------------------------------------------------

def _dead_pid() -> int:
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


@pytest.mark.parametrize("to", ["lerobot", "mcap"])
def test_temporaries_of_a_killed_export_are_removed_by_the_next(built_dataset, tmp_path, capsys, to):
    out = tmp_path / ("x.mcap" if to == "mcap" else "x")
    stale = tmp_path / f".{out.name}.{_dead_pid()}.tmp"    # what a SIGKILLed export leaves
    (stale / "data").mkdir(parents=True)
    (stale / "data" / "partial.parquet").write_bytes(b"PAR1 half")
    running = tmp_path / f".{out.name}.{os.getppid()}.tmp"   # a live process's: must be kept
    running.write_bytes(b"in progress")
    other = tmp_path / f".other.{_dead_pid()}.tmp"           # another output's: not ours to touch
    other.write_bytes(b"x")
    rc, err = export(built_dataset, to, out, capsys)
    assert rc == 0, err
    assert not stale.exists() and running.exists() and other.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([out.name, running.name, other.name])


@pytest.fixture(scope="module")
def slow_dataset(tmp_path_factory):
    """Big enough that an export runs for a while after its temporary folder appears."""
    out = tmp_path_factory.mktemp("slow") / "ds"
    src = {"name": "proc", "type": "procedural", "episodes": 8,
           "params": {"frames": 40, "height": 96, "width": 128, "cameras": ["front", "left"]}}
    build(parse_recipe(tiny_recipe(sources=[src])), out, progress=False)
    return out


def _kill_once_temp_exists(cmd: list[str], parent: Path, pattern: str, timeout=60.0) -> int:
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + timeout
    while proc.poll() is None and time.time() < deadline:
        if list(parent.glob(pattern)):
            time.sleep(0.05)   # mid-way: some of the export written
            proc.send_signal(signal.SIGKILL)
            break
        time.sleep(0.002)
    return proc.wait()


def test_sigkilled_export_leaves_no_output_and_the_rerun_cleans_up(slow_dataset, tmp_path):
    out = tmp_path / "lr"
    cmd = [sys.executable, "-m", "dataengine.cli", "export", str(slow_dataset), "--to", "lerobot", str(out)]
    rc = _kill_once_temp_exists(cmd, tmp_path, ".lr.*.tmp")
    assert rc == -signal.SIGKILL, "the export finished before it could be killed"
    assert not out.exists()                          # never a partial output under the final name
    assert len(list(tmp_path.glob(".lr.*.tmp"))) == 1
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lr"]
    assert json.loads((out / "meta" / "info.json").read_text())["total_episodes"] == 8


def test_write_error_is_an_error_line_without_traceback(built_dataset, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("a file where a folder should be")
    for to, name in (("lerobot", "lr"), ("mcap", "x.mcap")):
        proc = subprocess.run([sys.executable, "-m", "dataengine.cli", "export", str(built_dataset),
                               "--to", to, str(blocker / name)], capture_output=True, text=True, check=False)
        assert proc.returncode == 2 and proc.stderr.startswith("error: ") and "Traceback" not in proc.stderr
        assert "is a file, not a folder" in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
