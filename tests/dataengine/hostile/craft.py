"""Crafting hostile datasets on the fly from a real built one (nothing large is kept in the repo).

`rewrite_shard` reads a shard's samples, lets a function change them (members as bytes, meta.json
as a dict or raw text) and writes the shard back in the writer's ustar layout, then fixes the
manifest entry (sha256, bytes, samples, keys) so that only the crafted defect remains.
"""

from __future__ import annotations

import hashlib
import io
import json
import shutil
import tarfile
from pathlib import Path

from dataengine.shards import iter_tar_samples


def copy_dataset(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def manifest(root: Path) -> dict:
    return json.loads((root / "manifest.json").read_text())


def write_manifest(root: Path, m: dict) -> None:
    (root / "manifest.json").write_text(json.dumps(m, indent=1))


def read_samples(path: Path) -> list[tuple[str, dict[str, bytes]]]:
    return list(iter_tar_samples(str(path)))


def tar_keys(path: Path) -> list[str]:
    """Sample keys in stored order, from member names only (works on shards the reader refuses)."""
    keys: list[str] = []
    with tarfile.open(path) as tar:
        for name in tar.getnames():
            key = name.split(".", 1)[0]
            if not keys or keys[-1] != key:
                keys.append(key)
    return keys


def write_tar(path: Path, samples: list[tuple[str, dict[str, bytes]]]) -> None:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w", format=tarfile.USTAR_FORMAT) as tar:
        for key, members in samples:
            for suffix in sorted(members):
                info = tarfile.TarInfo(f"{key}.{suffix}")
                info.size, info.mode = len(members[suffix]), 0o444
                tar.addfile(info, io.BytesIO(members[suffix]))
    path.write_bytes(buf.getvalue())


def refresh_entry(root: Path, index: int = 0) -> None:
    """Make manifest entry `index` agree with its shard file again (hash, size, count, keys)."""
    m = manifest(root)
    entry = m["shards"][index]
    path = root / entry["path"]
    keys = tar_keys(path)
    data = path.read_bytes()
    entry.update(sha256=hashlib.sha256(data).hexdigest(), bytes=len(data), samples=len(keys), keys=keys)
    write_manifest(root, m)


def rewrite_shard(root: Path, change, index: int = 0, sample: int = 0) -> tuple[Path, str]:
    """Apply change(key, members) -> (key, members) to one sample of shard `index`; returns the
    shard path and the (new) key of that sample."""
    path = root / manifest(root)["shards"][index]["path"]
    samples = read_samples(path)
    key, members = change(*samples[sample])
    samples[sample] = (key, members)
    write_tar(path, samples)
    refresh_entry(root, index)
    return path, key


def set_meta(**fields):
    """A `change` that sets meta.json fields (None deletes the field)."""
    def change(key, members):
        meta = json.loads(members["meta.json"])
        for name, value in fields.items():
            if value is None:
                meta.pop(name, None)
            else:
                meta[name] = value
        return key, {**members, "meta.json": json.dumps(meta).encode()}
    return change


def raw_meta(edit):
    """A `change` that edits meta.json as text (for what json.dumps cannot write)."""
    def change(key, members):
        return key, {**members, "meta.json": edit(members["meta.json"].decode()).encode()}
    return change


def set_member(name: str, data: bytes):
    def change(key, members):
        return key, {**members, name: data}
    return change


class CliResult:
    def __init__(self, returncode: int, stdout: str, stderr: str):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def run_cli(*args: str) -> CliResult:
    """`dataengine ARGS` in this process (the real CLI entry point, without a fresh interpreter's
    2 s of imports); an exception escaping `main` fails the test, as a traceback would."""
    import contextlib

    from dataengine.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(args))
    return CliResult(code, out.getvalue(), err.getvalue())
