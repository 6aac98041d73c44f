"""Episodes made in memory (a world model's generated clips, a converter's output) written as a
dataset folder that `open_dataset`, `verify`, `inspect` and `world-model reconstruct` read as they
read a build: the pipeline's own encode and shard-writing steps, then a manifest.

The folder is written under a hidden temporary name beside `out` and renamed when complete, so a
failure leaves nothing under the final name.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from dataclasses import asdict
from pathlib import Path
from typing import Iterable

from . import __version__
from .encoding import Encoding
from .episode import Episode
from .errors import InputError
from .manifest import build_manifest, write_manifest
from .pipeline import CheckEpisodes, EncodeSamples, TaskContext, TaskResult, WriteShards
from .plan import Task
from .store import LocalStore


class _Origin:
    """What the manifest says built the dataset (a recipe's fields, for in-memory episodes)."""

    def __init__(self, name: str, seed: int, description: dict):
        self.name, self.seed, self.description = name, seed, description
        self.sources = []

    def content_hash(self) -> str:
        return hashlib.sha256(json.dumps(self.description, sort_keys=True).encode()).hexdigest()[:16]


def write_episodes(episodes: Iterable[Episode], out: str | Path, name: str, seed: int = 0,
                   split: str = "test", description: dict | None = None,
                   encoding: Encoding = Encoding()) -> Path:
    """Write the episodes' cameras as samples of a new dataset folder `out`; returns it.
    `description` (JSON) says what made them (it goes in the manifest and each sample's provenance)."""
    out = Path(out)
    if out.exists() and (out.is_file() or any(out.iterdir())):
        raise InputError(f"{out}: output exists; remove it or choose another path")
    origin = _Origin(name, seed, description or {})
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        store = LocalStore(tmp)
        tmp.mkdir(parents=True)
        ctx = TaskContext(Task(f"{split}-00000", split, ()), store, "stop")
        provenance = {"recipe": name, "recipe_hash": origin.content_hash(), "seed": seed,
                      "dataengine_version": __version__, "generator": origin.description}
        items = CheckEpisodes().run(iter(episodes), ctx)
        items = EncodeSamples(encoding, _ProvenanceFor(provenance)).run(items, ctx)
        shards = [asdict(rec) for rec in WriteShards(64, 512 << 20).run(items, ctx)]
        t0 = time.time()
        result = TaskResult(ctx.task.task_id, shards, ctx.failures, ctx.counters, ctx.depth)
        write_manifest(store, build_manifest(origin, [result], time.time() - t0))
        if out.exists():
            out.rmdir()   # an empty folder the caller made
        os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


class _ProvenanceFor(dict):
    """Every source name gets the same provenance (EncodeSamples looks it up per episode)."""

    def __init__(self, provenance: dict):
        super().__init__()
        self.provenance = provenance

    def __getitem__(self, source: str) -> dict:
        return {**self.provenance, "source": {"type": "generated", "name": source}}
