"""manifest.json: the dataset's table of contents, written last (atomically) by a build.

It lists every shard (relative path, samples, bytes, sha256, keys), totals, per-split counts,
per-modality statistics, the format version, the recipe hash and the versions of the packages
used. Timestamps and host names live here, never in samples.
"""

from __future__ import annotations

import json
import platform
import socket
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, Iterable

from .errors import InputError
from .format import FORMAT_VERSION
from .stats import merge_depth, summarise_depth

MANIFEST = "manifest.json"
PACKAGES = ("tesseract-dataengine", "numpy", "opencv-python-headless", "webdataset", "pybullet",
            "torch", "av", "pydantic", "ray")


def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            pass
    return out


def build_manifest(recipe, results: Iterable, seconds: float) -> dict[str, Any]:
    results = sorted(results, key=lambda r: r.task_id)
    # Each shard entry names its split (the task id's prefix) so loaders can select splits.
    shards = [{**s, "split": r.task_id.rsplit("-", 1)[0]} for r in results for s in r.shards]
    counters: dict[str, int] = {}
    depth: dict[str, dict] = {}
    for r in results:
        for k, v in r.counters.items():
            counters[k] = counters.get(k, 0) + v
        for kind, s in r.depth.items():
            depth[kind] = merge_depth(depth.get(kind), s)
    splits: dict[str, int] = {}
    for r in results:
        split = r.task_id.rsplit("-", 1)[0]
        splits[split] = splits.get(split, 0) + sum(s["samples"] for s in r.shards)
    return {
        "format_version": FORMAT_VERSION, "recipe": recipe.name, "recipe_hash": recipe.content_hash(),
        "seed": recipe.seed, "shards": shards,
        "sources": {s.name: {"type": s.type, "episodes": s.episodes, "params": s.params}
                    for s in recipe.sources},
        "totals": {"samples": sum(s["samples"] for s in shards), "shards": len(shards),
                   "bytes": sum(s["bytes"] for s in shards), "episodes": counters.get("episodes", 0),
                   "frames": counters.get("frames", 0),
                   "failed_episodes": counters.get("failed_episodes", 0),
                   "failed_attempts": counters.get("failed_attempts", 0)},
        "splits": splits,
        "modalities": {k.split(":", 1)[1]: v for k, v in sorted(counters.items()) if k.startswith("modality:")},
        "depth": {kind: summarise_depth(s) for kind, s in sorted(depth.items())},
        "failures": [f for r in results for f in r.failures],
        "packages": package_versions(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "host": socket.gethostname(), "build_seconds": round(seconds, 3),
    }


def write_manifest(store, manifest: dict) -> None:
    store.write_atomic(MANIFEST, json.dumps(manifest, indent=1, sort_keys=True).encode())


def read_manifest(location: str | Path):
    """(store, manifest) from a dataset folder or URL, or the path/URL of its manifest.json."""
    from .store import make_store

    text = str(location).rstrip("/")
    root = text[: -len(MANIFEST) - 1] if text.endswith("/" + MANIFEST) or text == MANIFEST else text
    store = make_store(root or ".")
    where = store.join(MANIFEST)
    try:
        data = store.read_bytes(MANIFEST)
    except OSError as exc:
        raise InputError(f"{where}: cannot read manifest ({exc})") from exc
    if data is None:
        raise InputError(f"{where}: no manifest; is this a built dataset (is the build finished)?")
    try:
        manifest = json.loads(data)
    except ValueError as exc:
        raise InputError(f"{where}: manifest is not valid JSON ({exc})") from exc
    if not isinstance(manifest, dict) or "shards" not in manifest:
        raise InputError(f"{where}: manifest has no 'shards' list")
    return store, manifest
