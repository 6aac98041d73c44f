"""The family annotators `depth`, `normals` and `flow`: run a named estimator (built-in or plug-in,
dataengine/estimators) on every camera of an episode, cache its results and record provenance.

Recipe form (the estimator's own parameters are validated when the recipe loads):

    - type: depth
      params: {estimator: depth_anything, params: {weights: /models/da-v2-small, device: cuda}}

Options shared by the three: `overwrite` ("missing": keep what the camera already has, e.g. sensor
depth from the source; "always"), `if_missing` (the estimator's input is absent, e.g. no metric
depth for normals: "error" or "skip" that camera), `cache` (None: the estimator's default) and
`cache_dir` (default $DATAENGINE_CACHE or ~/.cache/tesseract-dataengine).
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field, ValidationError, field_validator

from ..episode import CameraClip, Episode
from ..errors import InputError
from ..estimators.base import (DepthResult, FlowResult, MissingInput, NormalResult,
                               estimator_class)
from .base import AnnotatorParams
from .cache import ResultCache, cache_key


class EstimatorAnnotatorParams(AnnotatorParams):
    family: ClassVar[str] = ""
    estimator: str
    params: dict[str, Any] = Field(default_factory=dict, validate_default=True)
    overwrite: Literal["missing", "always"] = "missing"
    if_missing: Literal["error", "skip"] = "error"
    cache: bool | None = None
    cache_dir: str | None = None

    @field_validator("params")
    @classmethod
    def _validate_estimator_params(cls, value, info):
        name = info.data.get("estimator")
        if name is None:
            return value
        try:
            est = estimator_class(cls.family, name)
            return est.Params.model_validate(value).model_dump(mode="json")
        except InputError as exc:
            raise ValueError(str(exc)) from None
        except ValidationError as exc:
            errs = "; ".join(f"params.{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
            raise ValueError(f"estimator {name!r}: {errs}") from None


class _EstimatedAnnotator:
    modality: ClassVar[str]          # CameraClip field it fills, and the provenance key
    provenance_key: ClassVar[str]

    def __init__(self, params: EstimatorAnnotatorParams):
        self.params = params
        self._estimator = None

    @property
    def estimator(self):
        if self._estimator is None:
            cls = estimator_class(self.params.family, self.params.estimator)
            self._estimator = cls(cls.Params.model_validate(self.params.params))
        return self._estimator

    def identity(self) -> dict:
        return self.estimator.identity()

    def check_ready(self) -> None:
        """The estimator's own readiness check (weights folders), when it has one."""
        check = getattr(self.estimator, "check_ready", None)
        if check is not None:
            check()

    def annotate(self, episode: Episode) -> Episode:
        # A pass-through estimator (sensor depth) checks and marks what the camera already has.
        passthrough = getattr(self.estimator, "passthrough", False)
        for cam in episode.cameras:
            has = getattr(cam, self.modality) is not None
            if has and self.params.overwrite == "missing" and not passthrough:
                continue
            where = f"episode {episode.episode_id!r} camera {cam.name!r}"
            try:
                arrays = self._arrays_for(cam)
            except MissingInput as exc:
                if self.params.if_missing == "skip":
                    continue
                raise InputError(f"{where}: {self.params.family} estimator "
                                 f"{self.params.estimator!r}: {exc}") from exc
            self.apply(cam, arrays, where)
            if not (passthrough and self.provenance_key in cam.provenance):
                cam.provenance[self.provenance_key] = self.identity()
        return episode

    def _arrays_for(self, cam: CameraClip) -> dict[str, np.ndarray]:
        est = self.estimator
        use_cache = est.cache_by_default if self.params.cache is None else self.params.cache
        if not use_cache:
            return self.to_arrays(est.estimate(cam))
        inputs = {}
        for name in est.inputs:
            value = getattr(cam, name)
            if value is None:
                return self.to_arrays(est.estimate(cam))   # let the estimator say what is missing
            inputs[name] = np.asarray(value)
        key = cache_key(self.params.family, est.identity(), getattr(est, "runtime_params", ()), inputs)
        cache = ResultCache(self.params.cache_dir)
        arrays = cache.get(self.params.family, key)
        if arrays is None:
            arrays = self.to_arrays(est.estimate(cam))
            cache.put(self.params.family, key, arrays)
        return arrays

    def to_arrays(self, result) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def apply(self, cam: CameraClip, arrays: dict[str, np.ndarray], where: str) -> None:
        raise NotImplementedError

    def _check(self, name: str, arr: np.ndarray, shape: tuple, where: str) -> np.ndarray:
        if tuple(arr.shape) != shape:
            raise ValueError(f"{where}: estimator {self.params.estimator!r} returned {name} of "
                             f"shape {tuple(arr.shape)}, expected {shape}")
        return arr


class DepthAnnotator(_EstimatedAnnotator):
    class Params(EstimatorAnnotatorParams):
        family: ClassVar[str] = "depth"
        estimator: str = "sensor"

    modality, provenance_key = "depth", "depth"

    def to_arrays(self, r: DepthResult) -> dict[str, np.ndarray]:
        out = {"depth": np.asarray(r.depth, np.float32), "kind": np.array(r.kind)}
        if r.valid is not None:
            out["valid"] = np.asarray(r.valid, bool)
        return out

    def apply(self, cam, arrays, where):
        T, H, W = cam.rgb.shape[:3]
        kind = str(arrays["kind"])
        cam.depth = self._check("depth", arrays["depth"], (T, H, W), where)
        cam.depth_kind = kind
        valid = arrays.get("valid")
        if valid is None and kind != "metric":
            valid = np.ones((T, H, W), bool)   # 0 is a real value of relative depth
        cam.valid = None if valid is None else self._check("valid", valid, (T, H, W), where)


class NormalsAnnotator(_EstimatedAnnotator):
    class Params(EstimatorAnnotatorParams):
        family: ClassVar[str] = "normals"
        estimator: str = "from_depth"

    modality, provenance_key = "normal", "normal"

    def to_arrays(self, r: NormalResult) -> dict[str, np.ndarray]:
        return {"normal": np.asarray(r.normal, np.float32)}

    def apply(self, cam, arrays, where):
        T, H, W = cam.rgb.shape[:3]
        cam.normal = self._check("normal", arrays["normal"], (T, H, W, 3), where)


class FlowAnnotator(_EstimatedAnnotator):
    class Params(EstimatorAnnotatorParams):
        family: ClassVar[str] = "flow"
        estimator: str = "opencv_dis"

    modality, provenance_key = "flow", "flow"

    def to_arrays(self, r: FlowResult) -> dict[str, np.ndarray]:
        out = {"forward": np.asarray(r.forward, np.float32)}
        if r.backward is not None:
            out["backward"] = np.asarray(r.backward, np.float32)
        if r.valid is not None:
            out["valid"] = np.asarray(r.valid, bool)
        return out

    def apply(self, cam, arrays, where):
        T, H, W = cam.rgb.shape[:3]
        cam.flow = self._check("forward flow", arrays["forward"], (T, H, W, 2), where)
        if "backward" in arrays:
            cam.flow_backward = self._check("backward flow", arrays["backward"], (T, H, W, 2), where)
        if "valid" in arrays:
            cam.flow_valid = self._check("flow mask", arrays["valid"], (T, H, W), where)
