"""Registries of sources and annotators: built-ins plus third-party plug-ins from entry points.

Plug-ins are found through the entry point groups `dataengine.sources` and `dataengine.annotators`
and imported only when a recipe names them, so a broken or heavy plug-in costs nothing until used.
"""

from __future__ import annotations

import importlib
import os
from importlib.metadata import entry_points

from .errors import InputError

BUILTIN_SOURCES = {
    "procedural": "dataengine.sources.procedural:ProceduralSource",
    "pybullet": "dataengine.sources.pybullet:PyBulletSource",
    "lerobot": "dataengine.sources.lerobot:LeRobotSource",
    "video": "dataengine.sources.video:VideoSource",
    "frame_folder": "dataengine.sources.frame_folder:FrameFolderSource",
    "mcap": "dataengine.sources.mcap_log:McapSource",
}
BUILTIN_ANNOTATORS = {
    "normals_from_depth": "dataengine.annotators.normals_from_depth:NormalsFromDepth",
}
GROUPS = {"source": ("dataengine.sources", BUILTIN_SOURCES),
          "annotator": ("dataengine.annotators", BUILTIN_ANNOTATORS)}


def _from_environment(kind: str) -> dict[str, str]:
    """Plug-ins named in DATAENGINE_PLUGINS ("source:name=module:attr,annotator:name=module:attr"):
    a way to use a plug-in without packaging it; worker processes inherit the variable."""
    found = {}
    for entry in filter(None, os.environ.get("DATAENGINE_PLUGINS", "").split(",")):
        k, _, rest = entry.strip().partition(":")
        name, _, target = rest.partition("=")
        if k == kind and name and ":" in target:
            found[name] = target
    return found


def available(kind: str) -> dict[str, str]:
    """name -> 'module:attr' for every registered plug-in of a kind ('source' or 'annotator')."""
    group, builtins = GROUPS[kind]
    found = dict(builtins)
    for ep in entry_points(group=group):
        found.setdefault(ep.name, ep.value)
    found.update(_from_environment(kind))
    return found


def load_class(kind: str, name: str):
    """Import the class registered under `name`; InputError listing the known names if absent."""
    known = available(kind)
    if name not in known:
        raise InputError(f"unknown {kind} type {name!r}; known: {', '.join(sorted(known))}")
    module, _, attr = known[name].partition(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise InputError(f"{kind} {name!r} ({known[name]}) failed to load: {exc}") from exc
