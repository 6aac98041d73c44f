"""Read-only and full output folders for `dataengine build` and `dataengine export`: an `error:`
line (exit 2 for an unwritable folder, 1 for a full disk), no traceback, nothing left behind by a
failed export, and a build that resumes to the clean build's bytes once the disk is fixed.

The disks are real: as root, chmod does not stop writes, so the commands run in a private mount
namespace (`unshare -m`) on a small tmpfs (ENOSPC) or a read-only bind mount (EROFS), which
vanish with the namespace. Without root, the read-only cases use chmod 0o555 and the full-disk
cases are skipped (no way to mount a small file system).
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from dataengine.build import build
from dataengine.recipe import parse_recipe
from tests.conftest import tiny_recipe, write_recipe

ROOT = os.geteuid() == 0


def _can_mount() -> bool:
    if not ROOT or shutil.which("unshare") is None:
        return False
    with tempfile.TemporaryDirectory() as d:
        probe = f"mount -t tmpfs -o size=16k tmpfs {shlex.quote(d)}"
        return subprocess.run(["unshare", "-m", "sh", "-c", probe], capture_output=True, check=False).returncode == 0


MOUNT = _can_mount()
needs_mount = pytest.mark.skipif(not MOUNT, reason="needs root and unshare -m to mount a small tmpfs")
read_only_possible = pytest.mark.skipif(ROOT and not MOUNT, reason="root ignores chmod and "
                                        "unshare -m (for a read-only bind mount) is not available")


def run_script(tmp_path: Path, lines: list[str]) -> dict[str, tuple[int, str, str]]:
    """Run shell lines (in a private mount namespace when root). `step NAME CMD...` records a
    command's exit status, stdout and stderr; any other failing line aborts the script."""
    logs = tmp_path / "logs"
    logs.mkdir()
    script = ["set -u", f"PY={shlex.quote(sys.executable)}", f"LOGS={shlex.quote(str(logs))}",
              'step() { n=$1; shift; "$@" > "$LOGS/$n.out" 2> "$LOGS/$n.err"; echo $? > "$LOGS/$n.rc"; }',
              *[line if line.startswith("step ") else f"{line} || exit 99" for line in lines]]
    cmd = ["unshare", "-m", "bash", "-c", "\n".join(script)] if ROOT else ["bash", "-c", "\n".join(script)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=Path(__file__).parents[3], check=False)
    assert proc.returncode == 0, proc.stderr
    return {p.stem: (int(p.read_text()), (logs / f"{p.stem}.out").read_text(),
                     (logs / f"{p.stem}.err").read_text()) for p in logs.glob("*.rc")}


def q(path) -> str:
    return shlex.quote(str(path))


def dataengine(*args) -> str:
    return '"$PY" -m dataengine.cli ' + " ".join(q(a) for a in args)


def read_only(folder: Path) -> str:
    if ROOT:
        return f"mount --bind {q(folder)} {q(folder)} && mount -o remount,bind,ro {q(folder)}"
    return f"chmod 0555 {q(folder)}"


def writable(folder: Path) -> str:
    return f"umount {q(folder)}" if ROOT else f"chmod 0755 {q(folder)}"


def assert_error_line(result, code: int, text: str) -> None:
    rc, _, err = result
    assert rc == code, err
    assert err.startswith("error: ") and text in err and "Traceback" not in err, err


def shard_bytes(root: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((root / "shards").glob("*.tar"))}


@pytest.fixture
def recipe(tmp_path) -> Path:
    return write_recipe(tmp_path / "tiny.yaml", tiny_recipe())


@pytest.fixture
def clean(tmp_path, recipe) -> Path:
    out = tmp_path / "clean"
    build(parse_recipe(tiny_recipe()), out, progress=False)
    return out


# -- build ------------------------------------------------------------------------------------

@needs_mount
def test_build_on_a_full_disk_errors_then_resumes_to_the_clean_bytes(tmp_path, recipe, clean):
    disk, copy = tmp_path / "disk", tmp_path / "copy"
    disk.mkdir()
    # Room for the first task (its shards, record, recipe.yaml) but not the second's first shard.
    first = sum(p.stat().st_size for p in (clean / "shards").glob("train-00000-*.tar"))
    res = run_script(tmp_path, [
        f"mount -t tmpfs -o size={(first + 24576) // 1024}k tmpfs {q(disk)}",
        f"step full {dataengine('build', recipe, '--out', disk / 'ds', '--quiet')}",
        f"ls -A {q(disk / 'ds')} > {q(tmp_path / 'after_full.txt')}",
        f"mount -o remount,size=16m {q(disk)}",
        f"step resumed {dataengine('build', recipe, '--out', disk / 'ds', '--quiet')}",
        f"cp -a {q(disk / 'ds')} {q(copy)}"])
    assert_error_line(res["full"], 1, "No space left on device")
    assert "rerun the same command to resume" in res["full"][2]
    assert "manifest.json" not in (tmp_path / "after_full.txt").read_text().split()
    assert res["resumed"][0] == 0, res["resumed"][2]
    assert "1 already done" in res["resumed"][1]          # the first task survived the full disk
    assert shard_bytes(copy) == shard_bytes(clean)


@read_only_possible
@pytest.mark.parametrize("where", ["out", "shards"])
def test_build_into_a_read_only_folder_errors_then_resumes(tmp_path, recipe, clean, where):
    out = tmp_path / "ds"
    if where == "out":     # nothing written yet
        blocked = out
        blocked.mkdir()
    else:                  # mid-build: the state a build killed before its last task leaves
        blocked = out / "shards"
        build(parse_recipe(tiny_recipe()), out, progress=False)
        for path in [out / "manifest.json", out / "_progress" / "val-00000.json",
                     *blocked.glob("val-00000-*.tar")]:
            path.unlink()
    res = run_script(tmp_path, [
        read_only(blocked),
        f"step ro {dataengine('build', recipe, '--out', out, '--quiet')}",
        writable(blocked),
        f"step fixed {dataengine('build', recipe, '--out', out, '--quiet')}"])
    assert_error_line(res["ro"], 2, "Read-only file system" if ROOT else "Permission denied")
    assert res["fixed"][0] == 0, res["fixed"][2]
    assert shard_bytes(out) == shard_bytes(clean)
    assert not [p for p in out.rglob(".*") if p.name.endswith(".tmp")]


def test_build_under_a_regular_file_is_an_error_line(tmp_path, recipe):
    (tmp_path / "file").write_text("not a folder")
    proc = subprocess.run([sys.executable, "-m", "dataengine.cli", "build", str(recipe), "--out",
                           str(tmp_path / "file" / "ds"), "--quiet"], capture_output=True, text=True, check=False)
    assert proc.returncode == 2 and proc.stderr.startswith("error: "), proc.stderr
    assert "build stopped" in proc.stderr and "Traceback" not in proc.stderr


# -- export -----------------------------------------------------------------------------------

@needs_mount
@pytest.mark.parametrize("to,name", [("lerobot", "lr"), ("mcap", "x.mcap")])
def test_export_to_a_full_disk_errors_and_leaves_nothing(tmp_path, built_dataset, to, name):
    disk = tmp_path / "disk"
    disk.mkdir()
    res = run_script(tmp_path, [
        f"mount -t tmpfs -o size=32k tmpfs {q(disk)}",
        f"step full {dataengine('export', built_dataset, '--to', to, disk / name)}",
        f"ls -A {q(disk)} > {q(tmp_path / 'left.txt')}"])
    assert_error_line(res["full"], 1, "No space left on device" if to == "lerobot" else "I/O error")
    assert (tmp_path / "left.txt").read_text() == ""       # no output, no temporary


@read_only_possible
@pytest.mark.parametrize("to,name", [("lerobot", "lr"), ("mcap", "x.mcap")])
def test_export_into_a_read_only_folder_is_an_error_line(tmp_path, built_dataset, to, name):
    folder = tmp_path / "ro"
    folder.mkdir()
    res = run_script(tmp_path, [
        read_only(folder),
        f"step ro {dataengine('export', built_dataset, '--to', to, folder / name)}",
        writable(folder)])
    assert_error_line(res["ro"], 2, "Read-only file system" if ROOT else "Permission denied")
    assert list(folder.iterdir()) == []
