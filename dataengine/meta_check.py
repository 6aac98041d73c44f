"""Checks of a sample's meta.json fields before anything trusts them (loader, verify, export, inspect).

Each check names the field and what was expected; the caller adds shard and sample. Checked:
types, shapes and finiteness of everything the readers turn into arrays or sizes (K, poses,
num_frames, height/width, fps, depth/flow quantisation, keyframes, action/state), and the sample
key against the tar key. Fields a reader does not use stay unchecked (forward compatibility).
"""

from __future__ import annotations

import math
from numbers import Real
from typing import Any

import numpy as np

MAX_FRAMES = 100_000        # frames per clip
MAX_SIDE = 16_384           # pixels per image side
DEPTH_KINDS = ("metric", "relative", "disparity")


class MetaError(ValueError):
    """A meta.json field is missing, of the wrong type or shape, or not finite."""


def check_meta(meta: Any, key: str | None = None) -> None:
    """Raise MetaError naming the first bad field. `key`: the tar key the sample was stored under."""
    if not isinstance(meta, dict):
        raise MetaError(f"meta.json is a {type(meta).__name__}, expected an object")
    for name in ("episode_id", "camera"):
        _string(meta, name)
    if key is not None and "key" in meta and meta["key"] != key:
        raise MetaError(f"field 'key' is {_short(meta['key'])} but the sample is stored as {key!r}")
    T = _int(meta, "num_frames", 1, MAX_FRAMES)
    for name in ("height", "width"):
        if name in meta:
            _int(meta, name, 1, MAX_SIDE)
    if "fps" in meta and not (_finite(meta["fps"]) and meta["fps"] > 0):
        raise MetaError(f"field 'fps' is {_short(meta['fps'])}, expected a finite number > 0")
    K = float_array(meta["K"] if "K" in meta else None, (3, 3), "K")
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise MetaError("field 'K' has focal lengths <= 0, expected a pinhole [[fx,0,cx],[0,fy,cy],[0,0,1]]")
    poses = float_array(meta.get("T_world_cam"), (T, 4, 4), "T_world_cam")
    if np.abs(poses[:, 3] - [0, 0, 0, 1]).max() > 1e-6:
        raise MetaError("field 'T_world_cam' has a last row other than [0, 0, 0, 1]")
    _check_members(meta)
    _check_optional(meta, T)


def _check_members(meta: dict) -> None:
    members = meta.get("members")
    if not isinstance(members, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in members.items()):
        raise MetaError("field 'members' must map modality names to member names (strings)")
    if "depth" in members:
        info = _object(meta, "depth")
        if info.get("kind") not in DEPTH_KINDS:
            raise MetaError(f"field 'depth.kind' is {_short(info.get('kind'))}, expected one of {DEPTH_KINDS}")
        if members["depth"].endswith(".png"):
            _quantisation(info, "depth", ("offset", "step"))
    for modality in ("flow", "flow_backward"):
        if members.get(modality, "").endswith(".png"):
            _quantisation(_object(meta, "flow"), "flow", ("step_px",))


def _check_optional(meta: dict, T: int) -> None:
    for name in ("instruction", "embodiment", "split", "prompt", "source"):
        if name in meta and not isinstance(meta[name], str):
            raise MetaError(f"field {name!r} is a {type(meta[name]).__name__}, expected a string")
    if "keyframes" in meta:
        kf = meta["keyframes"]
        if not isinstance(kf, list) or not all(_is_int(i) and 0 <= i < T for i in kf):
            raise MetaError(f"field 'keyframes' must be a list of frame indices in [0, {T})")
    for name in ("action", "state", "ee_pose"):
        if name in meta:
            arr = float_array(meta[name], None, name)
            if arr.ndim < 2 or arr.shape[0] != T:
                raise MetaError(f"field {name!r} is {list(arr.shape)}, expected [{T}, D] (one row per frame)")


def float_array(value: Any, shape: tuple[int, ...] | None, name: str) -> np.ndarray:
    """A finite float64 array of `shape` (None: any rectangular shape) from a JSON value."""
    want = "x".join(map(str, shape)) if shape else "rectangular"
    if not isinstance(value, list):
        raise MetaError(f"field {name!r} is {_short(value)}, expected a {want} array of numbers")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (ValueError, TypeError) as exc:
        raise MetaError(f"field {name!r} is not a {want} array of numbers ({_short(exc)})") from None
    if shape is not None and arr.shape != shape:
        raise MetaError(f"field {name!r} has shape {list(arr.shape)}, expected {list(shape)}")
    if not np.isfinite(arr).all():
        raise MetaError(f"field {name!r} holds non-finite values")
    return arr


def _quantisation(info: dict, where: str, fields: tuple[str, ...]) -> None:
    for f in fields:
        v = info.get(f)
        if not _finite(v) or (f != "offset" and v <= 0):
            raise MetaError(f"field '{where}.{f}' is {_short(v)}, expected a finite number"
                            + ("" if f == "offset" else " > 0"))


def _object(meta: dict, name: str) -> dict:
    if not isinstance(meta.get(name), dict):
        raise MetaError(f"field {name!r} is {_short(meta.get(name))}, expected an object")
    return meta[name]


def _string(meta: dict, name: str) -> str:
    v = meta.get(name)
    if not isinstance(v, str) or not v:
        raise MetaError(f"field {name!r} is {_short(v)}, expected a non-empty string")
    return v


def _int(meta: dict, name: str, lo: int, hi: int) -> int:
    v = meta.get(name)
    if not _is_int(v) or not lo <= v <= hi:
        raise MetaError(f"field {name!r} is {_short(v)}, expected an integer in [{lo}, {hi}]")
    return v


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _finite(v: Any) -> bool:
    return isinstance(v, Real) and not isinstance(v, bool) and math.isfinite(v)


def _short(v: Any, limit: int = 60) -> str:
    """repr of an offending value, cut short: a hostile value is never echoed in full."""
    text = repr(v) if not isinstance(v, BaseException) else str(v)
    return text if len(text) <= limit else text[:limit] + "..."
