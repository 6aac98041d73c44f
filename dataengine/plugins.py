"""Registries of sources, annotators and estimators: entry points (the built-ins are entry points of
this package, declared in pyproject.toml) plus the DATAENGINE_PLUGINS variable.

Plug-ins are found through the entry point groups `dataengine.sources`, `dataengine.annotators` and
`dataengine.{depth,normal,flow}_estimators` and imported only when a recipe names them, so a broken
or heavy plug-in costs nothing until used.

A malformed plug-in spec is bad input (InputError, exit 2) naming where it came from: the
DATAENGINE_PLUGINS variable is checked whole whenever a registry is consulted (it is the user's own
setting, so a typo must not silently mean "unknown type"); an entry point is checked when a recipe
names it, like its import (a broken third-party package must not break unrelated builds).
"""

from __future__ import annotations

import importlib
import os
import re
from importlib.metadata import entry_points

from .errors import InputError
from .limits import clip, short_repr

ENV_VAR = "DATAENGINE_PLUGINS"
_TARGET_RE = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")
_NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_\-]*$")

PROJECT = "tesseract-dataengine"
# kind -> entry point group. The built-ins are registered exactly like third-party plug-ins, as
# entry points in pyproject.toml: that table is the one list of what exists (an install refreshes it).
GROUPS = {"source": "dataengine.sources", "annotator": "dataengine.annotators",
          "depth_estimator": "dataengine.depth_estimators", "normal_estimator": "dataengine.normal_estimators",
          "flow_estimator": "dataengine.flow_estimators"}


def _from_environment(kind: str) -> dict[str, str]:
    """Plug-ins named in DATAENGINE_PLUGINS ("source:name=module:attr,annotator:name=module:attr"):
    a way to use a plug-in without packaging it; worker processes inherit the variable."""
    found = {}
    for entry in filter(None, (e.strip() for e in os.environ.get(ENV_VAR, "").split(","))):
        k, name, target = _parse_entry(entry)
        if k == kind:
            found[name] = target
    return found


def _parse_entry(entry: str) -> tuple[str, str, str]:
    k, _, rest = entry.partition(":")
    name, _, target = rest.partition("=")
    if k not in GROUPS or not _NAME_RE.match(name) or not _TARGET_RE.match(target.strip()):
        raise InputError(f"{ENV_VAR} entry {short_repr(entry)}: expected KIND:NAME=MODULE:ATTR "
                         f"with KIND one of {', '.join(GROUPS)} (e.g. "
                         f"source:my_logs=my_module:MySource), entries separated by commas")
    return k, name, target.strip()


def _registry(kind: str) -> dict[str, tuple[str, str]]:
    """name -> ('module:attr', where it was registered) for every plug-in of a kind."""
    group = GROUPS[kind]
    found: dict[str, tuple[str, str]] = {}
    # Ours first: a third-party package cannot take over a built-in name.
    for ep in sorted(entry_points(group=group), key=lambda ep: _dist(ep) != PROJECT):
        dist = _dist(ep)
        where = "built-in" if dist == PROJECT else \
            f"entry point {ep.name!r} in group {group!r}" + (f" of {dist}" if dist else "")
        found.setdefault(ep.name, (ep.value, where))
    found.update({n: (t, ENV_VAR) for n, t in _from_environment(kind).items()})
    return found


def _dist(ep) -> str | None:
    return getattr(ep.dist, "name", None)


def available(kind: str) -> dict[str, str]:
    """name -> 'module:attr' for every registered plug-in of a kind ('source' or 'annotator')."""
    return {name: target for name, (target, _) in _registry(kind).items()}


def load_class(kind: str, name: str):
    """Import the class registered under `name`; InputError listing the known names if absent,
    or naming where a malformed or failing registration came from."""
    known = _registry(kind)
    if name not in known:
        raise InputError(f"unknown {kind} type {short_repr(name)}; known: {', '.join(sorted(known))}")
    target, where = known[name]
    prefix = f"{kind} {name!r} ({where}: {short_repr(target)})"
    if not _TARGET_RE.match(target):
        raise InputError(f"{prefix}: expected MODULE:ATTR, e.g. my_package.source:MySource")
    cls = _import(target, prefix)
    if not _has_params_model(cls):
        raise InputError(f"{prefix}: expected a class with a pydantic `Params` model, got "
                         f"{short_repr(cls)}")
    return cls


def _import(target: str, prefix: str):
    module, _, attr = target.partition(":")
    try:
        obj = importlib.import_module(module)
        for part in attr.split("."):
            obj = getattr(obj, part)
        return obj
    # A plug-in's module is third-party code run at import: whatever it raises is a bad plug-in,
    # reported as such (exit 2), not a traceback out of the recipe loader.
    except Exception as exc:
        raise InputError(f"{prefix} failed to load: {type(exc).__name__}: {clip(str(exc))}") from exc


def _has_params_model(cls) -> bool:
    from pydantic import BaseModel

    params = getattr(cls, "Params", None)
    return isinstance(cls, type) and isinstance(params, type) and issubclass(params, BaseModel)
