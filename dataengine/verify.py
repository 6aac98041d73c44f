"""`dataengine verify`: re-hash every shard, decode every sample, check it against the format."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import FormatError, ShardError
from .format import decode_sample
from .modalities import ARRAYS
from .manifest import read_manifest
from .shards import iter_tar_samples, open_stream
from .verify_values import value_problems


@dataclass
class VerifyReport:
    shards: int = 0
    samples: int = 0
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def sha256_url(url: str) -> str:
    h = hashlib.sha256()
    stream = open_stream(url)
    try:
        for block in iter(lambda: stream.read(1 << 20), b""):
            h.update(block)
    finally:
        stream.close()
    return h.hexdigest()


def check_sample(dec: dict, where: str) -> list[str]:
    """Format checks beyond decoding: shapes agree with meta, then the value checks the loader
    shares (dataengine/verify_values.py: depth finite and >= 0, normals unit length)."""
    meta, problems = dec["meta"], []
    T, H, W = meta["num_frames"], meta.get("height"), meta.get("width")
    for name in ARRAYS:
        if name in dec and tuple(dec[name].shape[:3]) != (T, H, W):
            problems.append(f"{where}: {name} has shape {dec[name].shape}, meta says {T}x{H}x{W}")
    if np.asarray(meta["T_world_cam"]).shape != (T, 4, 4):
        problems.append(f"{where}: T_world_cam is not [{T},4,4]")
    K = np.asarray(meta["K"])
    if K.shape != (3, 3) or K[0, 0] <= 0 or K[1, 1] <= 0:
        problems.append(f"{where}: K is not a valid pinhole matrix")
    problems += value_problems(dec, where)   # the loader refuses the same samples
    for name in ("action", "state"):
        if name in meta and len(meta[name]) != T:
            problems.append(f"{where}: {name} has {len(meta[name])} rows, expected {T}")
    return problems


def verify_dataset(path: str | Path, progress: bool = False) -> VerifyReport:
    store, manifest = read_manifest(path)
    report = VerifyReport()
    seen: set[str] = set()
    from tqdm import tqdm

    for entry in tqdm(manifest["shards"], unit="shard", disable=not progress, desc="verify"):
        report.shards += 1
        shard = store.join(entry["path"])
        if store.size(entry["path"]) is None:
            report.problems.append(f"{entry['path']}: missing")
            continue
        if sha256_url(shard) != entry["sha256"]:
            report.problems.append(f"{entry['path']}: sha256 differs from the manifest")
        keys = []
        try:
            for key, members in iter_tar_samples(str(shard)):
                keys.append(key)
                where = f"{entry['path']}: sample {key!r}"
                if key in seen:
                    report.problems.append(f"{where}: duplicate key")
                seen.add(key)
                try:
                    report.problems += check_sample(decode_sample(members, where, key=key), where)
                except FormatError as exc:
                    report.problems.append(str(exc))
        except ShardError as exc:
            report.problems.append(f"{entry['path']}: {exc}")
        report.samples += len(keys)
        if len(keys) != entry["samples"]:
            report.problems.append(f"{entry['path']}: {len(keys)} samples, manifest lists {entry['samples']}")
        elif isinstance(entry.get("keys"), list) and entry["keys"] != keys:
            report.problems.append(f"{entry['path']}: sample keys differ from the manifest's list")
    total = manifest.get("totals", {}).get("samples")
    if total is not None and total != report.samples:
        report.problems.append(f"manifest totals list {total} samples, shards hold {report.samples}")
    return report
