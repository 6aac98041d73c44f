"""Writing and reading tar shards safely.

Writing: a shard is written under a temporary name (".<name>.tmp", never ending in .tar), hashed
while written, fsynced, then renamed; the directory is fsynced so the rename survives a crash.
Reading: streaming (works on pipes and HTTP), regular files only, member sizes bounded, nothing is
ever unpickled; every error names the shard.
"""

from __future__ import annotations

import hashlib
import io
import os
import tarfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Iterator

from .errors import ShardError

MAX_MEMBER_BYTES = 1 << 30   # a single member larger than this is refused (untrusted input)
MAX_SAMPLE_BYTES = 2 << 30   # nor a sample whose members add up to more (sizes from tar headers)
MAX_SAMPLE_MEMBERS = 64      # our samples have at most ~12 members
TAR_BLOCK = 512


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def temp_name(final: Path) -> Path:
    """Hidden temporary name for `final`, unique per process: a worker orphaned by a killed build
    and the rerun that redoes its task never write the same temporary file."""
    return final.with_name(f".{final.name}.{os.getpid()}.tmp")


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write data to path via a temporary name + fsync + rename (readers see old or new, never half)."""
    path = Path(path)
    tmp = temp_name(path)
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)


class _HashingFile:
    """File wrapper counting bytes and computing sha256 of everything written."""

    def __init__(self, f: IO[bytes]):
        self.f, self.sha, self.size = f, hashlib.sha256(), 0

    def write(self, data) -> int:
        self.sha.update(data)
        self.size += len(data)
        return self.f.write(data)

    def tell(self) -> int:
        return self.size


@dataclass
class ShardRecord:
    path: str                 # relative to the dataset root
    samples: int
    bytes: int
    sha256: str
    keys: list[str] = field(default_factory=list)


def sample_tar_size(sample: dict) -> int:
    """Bytes a sample takes in a ustar stream (headers + padded data)."""
    total = 0
    for k, v in sample.items():
        if k.startswith("__"):
            continue
        total += TAR_BLOCK + (len(v) + TAR_BLOCK - 1) // TAR_BLOCK * TAR_BLOCK
    return total


class _TarSampleWriter:
    """Samples as ustar members `<key>.<suffix>`, sorted by suffix, with fixed headers (mtime 0,
    no owner names, mode 0444) so that the same samples always give the same bytes. This is the
    layout webdataset's TarWriter produces; we avoid importing webdataset (and torch) in workers."""

    def __init__(self, fileobj):
        self.tar = tarfile.open(fileobj=fileobj, mode="w|", format=tarfile.USTAR_FORMAT)

    def write(self, sample: dict) -> None:
        key = sample["__key__"]
        for suffix in sorted(k for k in sample if not k.startswith("__")):
            data = sample[suffix]
            info = tarfile.TarInfo(f"{key}.{suffix}")
            info.size, info.mtime, info.mode = len(data), 0, 0o444
            self.tar.addfile(info, io.BytesIO(data))

    def close(self) -> None:
        self.tar.close()


class ShardWriter:
    """Writes samples into `<root>/<prefix>-<part:03d>.tar` shards, rolling over on count/size.

    Deterministic bytes: members sorted by name, mtime 0, fixed user/group/mode.
    """

    def __init__(self, stage_dir: Path, rel_dir: str, prefix: str, max_samples: int, max_bytes: int,
                 publish=None):
        # Shards are written in `stage_dir`; `publish(local_path, rel_path)` then moves each closed
        # shard to its final place (None: stage_dir is the final place).
        self.stage_dir, self.rel_dir, self.prefix = Path(stage_dir), rel_dir, prefix
        self.max_samples, self.max_bytes = max_samples, max_bytes
        self.publish = publish
        self.records: list[ShardRecord] = []
        self._open = None

    def write(self, sample: dict) -> ShardRecord | None:
        """Add one sample; returns the record of a shard it closed to make room, if any."""
        size = sample_tar_size(sample)
        closed = None
        if self._open and (len(self._open["keys"]) >= self.max_samples or
                           self._open["payload"] + size > self.max_bytes):
            closed = self.close_current()
        if not self._open:
            self._start()
        self._open["writer"].write(sample)
        self._open["keys"].append(sample["__key__"])
        self._open["payload"] += size
        return closed

    def _start(self) -> None:
        name = f"{self.prefix}-{len(self.records):03d}.tar"
        final = self.stage_dir / name
        tmp = temp_name(final)
        f = open(tmp, "wb")
        hf = _HashingFile(f)
        writer = _TarSampleWriter(hf)
        self._open = {"name": name, "final": final, "tmp": tmp, "f": f, "hf": hf, "writer": writer,
                      "keys": [], "payload": 0}

    def close_current(self) -> ShardRecord | None:
        o, self._open = self._open, None
        if o is None:
            return None
        o["writer"].close()
        o["f"].flush()
        os.fsync(o["f"].fileno())
        o["f"].close()
        os.replace(o["tmp"], o["final"])
        fsync_dir(o["final"].parent)
        rel = f"{self.rel_dir}/{o['name']}"
        if self.publish is not None:
            self.publish(o["final"], rel)
        rec = ShardRecord(rel, len(o["keys"]), o["hf"].size, o["hf"].sha.hexdigest(), o["keys"])
        self.records.append(rec)
        return rec

    def abort(self) -> None:
        """Drop the shard in progress (its temporary file) after a failure."""
        o, self._open = self._open, None
        if o is not None:
            try:
                o["writer"].close()   # finish the TarFile first, or its destructor writes to a closed file
            except (OSError, ValueError, tarfile.TarError):
                pass                  # the shard is discarded anyway; the original error propagates
            o["f"].close()
            o["tmp"].unlink(missing_ok=True)


def open_stream(url: str):
    """A binary stream for a local path, file://, http(s):// or pipe: URL (webdataset's gopen),
    or any other fsspec URL (s3://, gs://, ...)."""
    scheme = url.split("://", 1)[0] if "://" in url else ""
    try:
        if scheme and scheme not in ("http", "https", "file"):
            import fsspec

            return fsspec.open(url, "rb").open()
        import webdataset as wds  # imports torch: keep it out of build workers

        return wds.gopen(url, "rb")
    except Exception as exc:  # gopen raises plain Exceptions for unknown schemes and failing pipes
        raise ShardError(f"{url}: cannot open shard ({exc})") from exc


def iter_tar_samples(url: str, stream=None) -> Iterator[tuple[str, dict[str, bytes]]]:
    """(key, {member suffix: bytes}) for each sample of a tar shard, in stored order.

    A sample's members must be contiguous (as every writer of this format produces). Raises
    ShardError naming the shard (and member) on truncation, corruption or unsafe members.
    """
    stream = open_stream(url) if stream is None else stream
    key, members, held = None, {}, 0
    try:
        with tarfile.open(fileobj=stream, mode="r|") as tar:
            for info in tar:
                if info.issparse():   # a few header bytes can claim gigabytes of zeros
                    raise ShardError(f"{url}: member {info.name!r} is a GNU sparse file; "
                                     "shards hold only plain members")
                if not info.isreg():
                    continue  # directories and links carry no sample data; never follow links
                base = info.name.rsplit("/", 1)[-1]
                k, dot, suffix = base.partition(".")
                if not dot or not k:
                    continue  # not a sample member (e.g. a README inside the tar)
                k = info.name[: len(info.name) - len(base)] + k
                if k != key:
                    if key is not None:
                        yield key, members
                    key, members, held = k, {}, 0
                _check_member(url, info, k, suffix, members, held)
                held += info.size
                members[suffix] = tar.extractfile(info).read()
    except (tarfile.TarError, EOFError, OSError, ValueError) as exc:
        raise ShardError(f"{url}: corrupt or truncated shard after sample {key!r} ({exc})") from exc
    finally:
        close = getattr(stream, "close", None)
        if close:
            close()
    if key is not None:
        yield key, members


def _check_member(url: str, info: tarfile.TarInfo, key: str, suffix: str, members: dict,
                  held: int) -> None:
    """Bounds from the tar header, before the member's bytes are read into memory."""
    if info.size > MAX_MEMBER_BYTES:
        raise ShardError(f"{url}: member {info.name!r} is {info.size} bytes, more than "
                         f"the {MAX_MEMBER_BYTES}-byte limit")
    if held + info.size > MAX_SAMPLE_BYTES:
        raise ShardError(f"{url}: sample {key!r} has more than {MAX_SAMPLE_BYTES} bytes of members")
    if len(members) >= MAX_SAMPLE_MEMBERS:
        raise ShardError(f"{url}: sample {key!r} has more than {MAX_SAMPLE_MEMBERS} members")
    if suffix in members:
        raise ShardError(f"{url}: sample {key!r} has member {suffix!r} twice")
