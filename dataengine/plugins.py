"""Registries of sources and annotators: built-ins plus third-party plug-ins from entry points.

Plug-ins are found through the entry point groups `dataengine.sources`, `dataengine.annotators` and
`dataengine.{depth,normal,flow}_estimators` and imported only when a recipe names them, so a broken
or heavy plug-in costs nothing until used.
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
    "depth": "dataengine.annotators.estimated:DepthAnnotator",
    "normals": "dataengine.annotators.estimated:NormalsAnnotator",
    "flow": "dataengine.annotators.estimated:FlowAnnotator",
}
# Estimators (dataengine/estimators): one registry per family, run by the family annotators.
BUILTIN_DEPTH_ESTIMATORS = {
    "sensor": "dataengine.estimators.sensor_depth:SensorDepth",
    "depth_anything": "dataengine.estimators.depth_anything:DepthAnything",
    "marigold": "dataengine.estimators.marigold:MarigoldDepth",
}
BUILTIN_NORMAL_ESTIMATORS = {
    "from_depth": "dataengine.estimators.normals_from_depth:NormalsFromMetricDepth",
    "marigold": "dataengine.estimators.marigold:MarigoldNormals",
}
BUILTIN_FLOW_ESTIMATORS = {
    "opencv_dis": "dataengine.estimators.flow_opencv:DISFlow",
    "opencv_farneback": "dataengine.estimators.flow_opencv:FarnebackFlow",
}
GROUPS = {"source": ("dataengine.sources", BUILTIN_SOURCES),
          "annotator": ("dataengine.annotators", BUILTIN_ANNOTATORS),
          "depth_estimator": ("dataengine.depth_estimators", BUILTIN_DEPTH_ESTIMATORS),
          "normal_estimator": ("dataengine.normal_estimators", BUILTIN_NORMAL_ESTIMATORS),
          "flow_estimator": ("dataengine.flow_estimators", BUILTIN_FLOW_ESTIMATORS)}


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
