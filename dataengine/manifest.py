"""manifest.json: the dataset's table of contents, written last (atomically) by a build.

It lists every shard (relative path, samples, bytes, sha256, keys), totals, per-split counts,
per-modality statistics, the format version, the recipe hash and the versions of the packages
used. Timestamps and host names live here, never in samples.
"""

from __future__ import annotations

import json
import platform
import re
import socket
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, Iterable

from .errors import InputError
from .format import FORMAT_VERSION
from .safe_json import load_json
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
        manifest = load_json(data, "manifest")
    except ValueError as exc:
        raise InputError(f"{where}: {exc}") from None
    check_shard_list(manifest, where, store)
    return store, manifest


_SHA256 = re.compile(r"^[0-9a-f]{64}$")


def check_shard_list(manifest, where: str, store=None) -> None:
    """The manifest's shard entries, as the loader and verify trust them: relative paths that stay
    inside the dataset root (no '..', no absolute path or URL, no link leading out), integer counts,
    a sha256. Raises InputError naming the entry and field."""
    if not isinstance(manifest, dict) or not isinstance(manifest.get("shards"), list):
        raise InputError(f"{where}: manifest has no 'shards' list")
    for i, entry in enumerate(manifest["shards"]):
        at = f"{where}: shards[{i}]"
        if not isinstance(entry, dict):
            raise InputError(f"{at} is not an object")
        _check_shard_path(entry.get("path"), at, store)
        for name in ("samples", "bytes"):
            v = entry.get(name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise InputError(f"{at}.{name} is {str(v)[:40]!r}, expected an integer >= 0")
        if not isinstance(entry.get("sha256"), str) or not _SHA256.match(entry["sha256"]):
            raise InputError(f"{at}.sha256 is not a 64-digit lower-case hex digest")
        if "split" in entry and not isinstance(entry["split"], str):
            raise InputError(f"{at}.split is not a string")


def _check_shard_path(path, at: str, store) -> None:
    if not isinstance(path, str) or not path.endswith(".tar") or "\0" in path:
        raise InputError(f"{at}.path is {str(path)[:80]!r}, expected a relative path to a .tar shard")
    parts = path.split("/")
    if path.startswith("/") or "://" in path or ".." in parts or "\\" in path:
        raise InputError(f"{at}.path {path[:80]!r} leaves the dataset root (shard paths are "
                         f"relative to it and may not contain '..')")
    if store is not None and not store.remote:
        real = (store.root / path).resolve()
        if not real.is_relative_to(store.root):
            raise InputError(f"{at}.path {path[:80]!r} resolves outside the dataset root ({real})")


_SUMMARY_FIELDS = {"recipe": str, "recipe_hash": str, "seed": int, "format_version": str, "created": str,
                   "totals": dict, "splits": dict, "modalities": dict, "depth": dict}
_TOTALS = ("samples", "episodes", "frames", "shards", "bytes", "failed_episodes")


def check_summary(manifest: dict, where: str) -> None:
    """The summary fields `dataengine info` prints; InputError naming the first bad one."""
    for name, kind in _SUMMARY_FIELDS.items():
        if not isinstance(manifest.get(name), kind) or isinstance(manifest.get(name), bool):
            raise InputError(f"{where}: field {name!r} is missing or not a {kind.__name__}")
    for name in _TOTALS:
        if not _is_number(manifest["totals"].get(name)):
            raise InputError(f"{where}: field 'totals.{name}' is missing or not a number")
    for group in ("splits", "modalities"):
        for k, v in manifest[group].items():
            if not _is_number(v):
                raise InputError(f"{where}: field '{group}.{k[:40]}' is not a number")
    for kind, d in manifest["depth"].items():
        at = f"depth.{kind[:40]}"
        if not isinstance(d, dict) or not _is_number(d.get("count")) or \
                not all(d.get(f) is None or _is_number(d[f]) for f in ("min", "max")):
            raise InputError(f"{where}: field '{at}' needs a number count and min, max numbers or null")
        if not isinstance(d.get("quantiles", {}), dict) or \
                not all(_is_number(v) for v in d.get("quantiles", {}).values()):
            raise InputError(f"{where}: field '{at}.quantiles' must map quantiles to numbers")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)
