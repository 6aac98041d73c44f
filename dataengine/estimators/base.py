"""The estimator interfaces: one per family, each a class with

- `Params`: a pydantic model of its recipe parameters (unknown keys are errors);
- `__init__(self, params)`: cheap and picklable (load models lazily, on first `estimate`);
- `inputs`: the CameraClip fields it reads, e.g. ("rgb",) or ("depth", "K"); they key the cache;
- `cache_by_default`: whether results are cached unless the recipe says otherwise (models: yes);
- optionally `runtime_params`: parameter names that do not change results (device, batch size):
  left out of the cache key; and `passthrough = True` for estimators that check and mark what
  the camera already has (sensor depth) instead of computing it;
- `identity() -> dict`: name, version, weights identity and parameters (stored as provenance);
- `estimate(self, clip) -> DepthResult | NormalResult | FlowResult` for its family.

`clip` is the dataengine.episode.CameraClip being annotated; estimators read it and never modify it.
Raise MissingInput when the clip lacks what the estimator needs (no sensor depth, no metric depth):
the annotator's `if_missing` option decides whether that is an error or leaves the camera as it is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol, runtime_checkable

import numpy as np
from pydantic import BaseModel, ConfigDict

from ..errors import InputError

# family -> plugins registry kind
FAMILIES = {"depth": "depth_estimator", "normals": "normal_estimator", "flow": "flow_estimator"}


class EstimatorParams(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, protected_namespaces=())


class MissingInput(InputError):
    """The clip lacks an input the estimator needs (e.g. sensor depth)."""


@dataclass
class DepthResult:
    depth: np.ndarray                 # [T,H,W] float32
    kind: str                         # "metric" | "relative" ([0,1], 0 = near) | "disparity"
    valid: np.ndarray | None = None   # [T,H,W] bool; None: depth > 0 (metric) or all (others)


@dataclass
class NormalResult:
    normal: np.ndarray                # [T,H,W,3] float32 unit, camera frame (OpenCV), facing camera
    valid: np.ndarray | None = None


@dataclass
class FlowResult:
    forward: np.ndarray               # [T,H,W,2] float32 t -> t+1 in pixels, last frame zero
    backward: np.ndarray | None = None  # [T,H,W,2] t -> t-1, first frame zero
    valid: np.ndarray | None = None   # [T,H,W] bool: forward flow passes the fwd-bwd check


@runtime_checkable
class Estimator(Protocol):
    Params: ClassVar[type[EstimatorParams]]
    inputs: ClassVar[tuple[str, ...]]
    cache_by_default: ClassVar[bool]

    def identity(self) -> dict: ...

    def estimate(self, clip): ...


def estimator_class(family: str, name: str):
    from ..plugins import load_class

    if family not in FAMILIES:
        raise InputError(f"unknown estimator family {family!r}; known: {', '.join(FAMILIES)}")
    return load_class(FAMILIES[family], name)


def make_estimator(family: str, name: str, params: dict | EstimatorParams | None = None):
    """Instantiate a registered estimator of a family by name with (raw or validated) params."""
    cls = estimator_class(family, name)
    if not isinstance(params, EstimatorParams):
        params = cls.Params.model_validate(params or {})
    return cls(params)
