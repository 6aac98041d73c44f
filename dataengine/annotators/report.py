"""What `dataengine annotate` tells at the end: per modality, how many episodes got it and from
which estimator (or from the source), and, plainly, where it was skipped and how to get it.

It is read from the stored samples (their members and `provenance.estimators`), so it is true of
the dataset as written, resumed builds included. Local shards are read member by member, skipping
the image data; remote shards are streamed whole.
"""

from __future__ import annotations

import json
import tarfile
from collections import Counter
from pathlib import Path

# annotator family -> the modality it fills (a sample member and a provenance key)
FAMILIES = {"depth": "depth", "normals": "normal", "flow": "flow"}
HOW_TO_GET = {
    ("depth", "sensor"): "no sensor depth; give --depth depth_anything --set depth.weights=DIR (or --depth "
                         "marigold), bring your own (frame folders: --depth-folder NAME), or read TesserAct's "
                         "side-by-side videos with --layout tesseract",
    ("normals", "from_depth"): "no metric depth to compute them from; give --normals marigold --set "
                               "normals.weights=DIR, or bring your own (frame folders: --normals-folder NAME)",
}


def stored_episodes(url: str) -> dict[str, tuple[set[str], dict[str, str]]]:
    """episode id -> (modalities stored on any camera, modality -> provenance name)."""
    from ..manifest import read_manifest

    store, manifest = read_manifest(url)
    episodes: dict[str, tuple[set[str], dict[str, str]]] = {}
    for shard in manifest["shards"]:
        for meta in _metas(store, shard["path"]):
            members, names = episodes.setdefault(meta["episode_id"], (set(), {}))
            members.update(meta.get("members", {}))
            for modality, prov in meta.get("provenance", {}).get("estimators", {}).items():
                names.setdefault(modality, str(prov.get("name", "?")) if isinstance(prov, dict) else "?")
    return episodes


def _metas(store, rel: str):
    if store.remote:
        from ..shards import iter_tar_samples

        for _, members in iter_tar_samples(store.join(rel)):
            yield json.loads(members["meta.json"])
        return
    with tarfile.open(Path(store.root) / rel, "r:") as tar:
        for info in tar:
            if info.isreg() and info.name.endswith(".meta.json"):
                yield json.loads(tar.extractfile(info).read())


def modality_lines(url: str, recipe) -> list[str]:
    episodes = stored_episodes(url)
    n = len(episodes)
    annotators = _family_params(recipe)
    lines = []
    for family, modality in FAMILIES.items():
        got = Counter(names.get(modality, "source") for members, names in episodes.values()
                      if modality in members)
        lines.append(_line(family, sum(got.values()), n, got, annotators.get(family)))
    return lines


def _family_params(recipe) -> dict[str, dict]:
    """family -> the params of the recipe's (first) annotator for it."""
    out: dict[str, dict] = {}
    for a in recipe.annotators:
        family = "normals" if a.type == "normals_from_depth" else a.type
        if family in FAMILIES:
            out.setdefault(family, a.params)
    return out


def _line(family: str, with_it: int, n: int, got: Counter, annotator: dict | None) -> str:
    origin = ", ".join(f"{name} {count}" if len(got) > 1 else name for name, count in sorted(got.items()))
    if with_it == n:
        return f"{family}: {n}/{n} episodes ({origin})" if n else f"{family}: no episodes stored"
    if annotator is None:
        why = f"left out: --{family} none" if not with_it else "not annotated; the source gave it"
    else:
        est = annotator.get("estimator", "?")
        why = HOW_TO_GET.get((family, est), f"estimator {est} had no input for them")
    skipped = f"skipped on {n - with_it}/{n} episodes ({why})"
    return f"{family}: {with_it}/{n} episodes ({origin}); {skipped}" if with_it else f"{family}: {skipped}"
