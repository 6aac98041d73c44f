"""Recipes: YAML files loaded into typed, validated configs before any work starts.

A bad recipe raises RecipeError naming the file, the key path (e.g. `sources[0].params.frames`) and
what was expected. Source and annotator parameters are validated by the plug-in's own `Params`
model, so the whole recipe is checked before the first sample.

Hostile or mistaken input is bounded before validation starts (dataengine/safe_yaml.py,
dataengine/limits.py): a recipe file is at most 1 MiB and 100,000 values with YAML aliases
expanded; duplicate keys, nan and inf are errors; episodes, frames, image sides and frame rates
have upper bounds; an error message echoes at most a short repr of the offending value.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .encoding import Encoding
from .errors import InputError, RecipeError
from .limits import (
    MAX_EPISODES,
    MAX_RECIPE_BYTES,
    MAX_RECIPE_DEPTH,
    MAX_RECIPE_NODES,
    clip,
    short_repr,
    source_param_problems,
)
from .safe_yaml import format_loc as _format_loc
from .safe_yaml import load as _load_yaml

NAME_PATTERN = r"^[a-z0-9][a-z0-9_]*$"
_SIZE_RE = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*([kmgt]?i?b?)\s*$", re.I)
_UNITS = {"": 1, "b": 1, "k": 1e3, "kb": 1e3, "kib": 2**10, "m": 1e6, "mb": 1e6, "mib": 2**20,
          "g": 1e9, "gb": 1e9, "gib": 2**30, "t": 1e12, "tb": 1e12, "tib": 2**40}


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SourceConfig(_Strict):
    name: str = Field(pattern=NAME_PATTERN, description="unique name; prefixes episode ids")
    type: str = Field(description="registered source type, e.g. procedural, pybullet, video")
    episodes: int | None = Field(None, ge=1, le=MAX_EPISODES,
                                 description="episodes to build (None: all the source has)")
    params: dict[str, Any] = Field(default_factory=dict)


class AnnotatorConfig(_Strict):
    type: str
    params: dict[str, Any] = Field(default_factory=dict)
    sources: list[str] | None = Field(None, description="source names to annotate (default: all)")


class ShardConfig(_Strict):
    max_samples: int = Field(64, ge=1, description="samples per shard at most")
    max_bytes: int = Field(256 * 10**6, ge=1024, description="bytes per shard at most (e.g. '256MB')")
    episodes_per_task: int = Field(4, ge=1, description="episodes in one unit of scheduling")

    @field_validator("max_bytes", mode="before")
    @classmethod
    def _parse_size(cls, v):
        if isinstance(v, str):
            m = _SIZE_RE.match(v)
            if not m or m.group(2).lower() not in _UNITS:
                raise ValueError(f"expected a size like 64MB or 1GiB, got {v!r}")
            return int(float(m.group(1)) * _UNITS[m.group(2).lower()])
        return v


class ExecutorConfig(_Strict):
    type: Literal["local", "ray"] = "local"
    workers: int = Field(2, ge=0, description="worker processes (0: run in the calling process)")
    address: str | None = Field(None, description="Ray cluster address; None starts a local one")
    max_retries: int = Field(3, ge=0, description="Ray: retries of a task whose worker died")
    actors: int = Field(0, ge=0, description="Ray: run tasks on this many long-lived actors, which "
                        "keep estimator models loaded between tasks (0: plain Ray tasks)")
    num_gpus: float = Field(0.0, ge=0, description="Ray: GPUs per task or actor (model-backed annotators)")


class Recipe(_Strict):
    name: str = Field(pattern=NAME_PATTERN)
    seed: int = Field(0, ge=0)
    sources: list[SourceConfig] = Field(min_length=1)
    annotators: list[AnnotatorConfig] = Field(default_factory=list)
    splits: dict[str, float] = Field(default_factory=lambda: {"train": 1.0})
    shards: ShardConfig = Field(default_factory=ShardConfig)
    encoding: Encoding = Field(default_factory=Encoding)
    executor: ExecutorConfig = Field(default_factory=ExecutorConfig)
    on_error: Literal["stop", "skip"] = "stop"
    max_failures: int | None = Field(None, ge=0, description="stop once this many units failed")

    @field_validator("splits")
    @classmethod
    def _check_splits(cls, v: dict[str, float]):
        if not v:
            raise ValueError("at least one split is needed")
        for name, frac in v.items():
            if not re.match(NAME_PATTERN, name):
                raise ValueError(f"split name {name!r} must match {NAME_PATTERN}")
            if not 0 < frac <= 1:
                raise ValueError(f"split {name!r} fraction {frac} must be in (0, 1]")
        if abs(sum(v.values()) - 1) > 1e-6:
            raise ValueError(f"split fractions must sum to 1, got {sum(v.values())}")
        return v

    @model_validator(mode="after")
    def _check_names(self):
        names = [s.name for s in self.sources]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"source names must be unique; repeated: {dup}")
        for i, a in enumerate(self.annotators):
            unknown = sorted(set(a.sources or []) - set(names))
            if unknown:
                raise ValueError(f"annotators[{i}].sources names unknown sources {unknown}")
        return self

    def content_hash(self) -> str:
        """Hash of everything that decides the samples (not the executor: any executor, same bytes)."""
        data = self.model_dump(mode="json", exclude={"executor"})
        text = json.dumps(data, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)


MAX_ERRORS_SHOWN = 20   # a list of 10,000 bad items is one mistake, not 10,000 lines


def _raise_validation(path: str, exc: ValidationError, prefix: tuple = ()) -> None:
    errors = exc.errors(include_url=False)
    lines = [_error_line(path, err, prefix) for err in errors[:MAX_ERRORS_SHOWN]]
    if len(errors) > MAX_ERRORS_SHOWN:
        lines.append(f"{path}: ... and {len(errors) - MAX_ERRORS_SHOWN} more problems")
    raise RecipeError("\n".join(lines))


def _error_line(path: str, err: dict, prefix: tuple) -> str:
    # The input is echoed through short_repr only: pydantic hands back the object itself, which
    # may be a huge string or an alias-expanded structure; a validator's message may quote it too.
    loc = _format_loc(prefix + tuple(p for p in err["loc"] if p != "function-after"))
    got = err.get("input")
    got_text = "" if err["type"] == "missing" or isinstance(got, dict) else f" (got {short_repr(got)})"
    return f"{path}: {loc}: {clip(err['msg'])}{got_text}"


def _check_values(data: Any, path: str) -> None:
    """Bounded walk of parsed data: at most MAX_RECIPE_NODES values (objects shared or cycled by a
    Python caller count each time they appear, as validation would see them), MAX_RECIPE_DEPTH
    levels, and no nan/inf anywhere (they pass `gt=0` style bounds and poison hashes and maths)."""
    count, stack = 0, [(data, ())]
    while stack:
        value, loc = stack.pop()
        count += 1
        where = f"{path}: {_format_loc(loc)}"
        if count > MAX_RECIPE_NODES:
            raise RecipeError(f"{where}: the recipe holds more than {MAX_RECIPE_NODES} values")
        if len(loc) > MAX_RECIPE_DEPTH:
            raise RecipeError(f"{where}: nested more than {MAX_RECIPE_DEPTH} levels deep")
        if isinstance(value, float) and not math.isfinite(value):
            raise RecipeError(f"{where}: {value} is not a finite number "
                              f"(nan and inf are not accepted in recipes)")
        if isinstance(value, dict):
            stack += [(v, loc + (k,)) for k, v in reversed(list(value.items()))]
            stack += [(k, loc) for k in value if isinstance(k, float)]   # keys: nan only
        elif isinstance(value, (list, tuple)):
            stack += [(v, loc + (i,)) for i, v in reversed(list(enumerate(value)))]


# The limits one by one allow 10,000 frames of 4096x4096: together they must hold too. An episode's
# decoded arrays (all cameras) may take what the loader's default per-sample budget allows
# (format.MAX_SAMPLE_DECODED_BYTES), so every sample a build writes is also one the loader reads.
MAX_EPISODE_BYTES = 4 << 30
RGBDN_BYTES_PER_PIXEL = 3 + 5 + 12      # uint8 RGB, float32 depth + validity, float32 normals
FLOW_BYTES_PER_PIXEL = 8 + 8 + 1        # forward and backward float32 flow, validity


def _check_limits(recipe: Recipe, path: str) -> None:
    """Size and length bounds on every source's validated params (docs in dataengine/limits.py),
    so a build never starts planning or decoding toward a 100,000-pixel frame, and then their
    product: the decoded bytes of one episode."""
    lines = [f"{path}: sources[{i}].params.{key}: expected {expected}"
             for i, src in enumerate(recipe.sources)
             for key, expected in source_param_problems(src.params)]
    if not lines:
        flow = any(a.type == "flow" for a in recipe.annotators)
        lines = [f"{path}: sources[{i}].params: {problem}" for i, src in enumerate(recipe.sources)
                 for problem in [_episode_budget_problem(src.params, flow)] if problem]
    if lines:
        raise RecipeError("\n".join(lines))


def _episode_budget_problem(params: dict[str, Any], flow: bool) -> str | None:
    """The episode's decoded size when the params fix it (frame count and image size), over
    MAX_EPISODE_BYTES; None when within it or not known before the input is read (videos
    without num_frames/max_frames or resize/crop: bounded while decoding instead)."""
    frames = next((params[k] for k in ("frames", "num_frames", "max_frames")
                   if isinstance(params.get(k), int)), None)
    size = next((params[k] for k in ("crop", "resize") if isinstance(params.get(k), (list, tuple))), None)
    if size is None and isinstance(params.get("height"), int) and isinstance(params.get("width"), int):
        size = (params["height"], params["width"])
    if frames is None or size is None:
        return None
    cameras = len(params["cameras"]) if isinstance(params.get("cameras"), list) and params["cameras"] else 1
    per_pixel = RGBDN_BYTES_PER_PIXEL + (FLOW_BYTES_PER_PIXEL if flow else 0)
    need = frames * size[0] * size[1] * cameras * per_pixel
    if need <= MAX_EPISODE_BYTES:
        return None
    return (f"{frames} frames of {size[0]}x{size[1]} x {cameras} camera(s) x {per_pixel} bytes a pixel "
            f"(RGB, depth, normals{', flow' if flow else ''}) is {need / 2**30:.1f} GiB per episode, "
            f"more than the {MAX_EPISODE_BYTES >> 30} GiB an episode may take; expected fewer frames, "
            f"smaller images or fewer cameras")


def parse_recipe(data: Any, path: str = "<recipe>") -> Recipe:
    """Validate a recipe dict (already parsed YAML), including every plug-in's parameters."""
    if not isinstance(data, dict):
        raise RecipeError(f"{path}: <top level>: expected a mapping, got {type(data).__name__}")
    _check_values(data, path)
    try:
        recipe = Recipe.model_validate(data)
    except ValidationError as exc:
        _raise_validation(path, exc)
    recipe = _validate_plugins(recipe, path)
    _check_values(recipe.model_dump(), path)   # again: "inf" as a string becomes a float inside
    _check_limits(recipe, path)
    return recipe


def _validate_plugins(recipe: Recipe, path: str) -> Recipe:
    """Each source's and annotator's params validated (defaults filled in) by its own Params model."""
    sources = [_resolved(cfg, "source", "sources", i, path) for i, cfg in enumerate(recipe.sources)]
    annotators = [_resolved(cfg, "annotator", "annotators", i, path)
                  for i, cfg in enumerate(recipe.annotators)]
    return recipe.model_copy(update={"sources": sources, "annotators": annotators})


def _resolved(cfg, kind: str, key: str, index: int, path: str):
    from .plugins import load_class

    try:
        cls = load_class(kind, cfg.type)
    except InputError as exc:
        raise RecipeError(f"{path}: {key}[{index}].type: {clip(str(exc))}") from exc
    try:
        params = cls.Params.model_validate(cfg.params)
    except ValidationError as exc:
        _raise_validation(path, exc, (key, index, "params"))
    dumped = params.model_dump(mode="json")
    for name in getattr(cls.Params, "identity_neutral_defaults", ()):
        if getattr(params, name) == cls.Params.model_fields[name].default:
            dumped.pop(name)
    return cfg.model_copy(update={"params": dumped})


def load_recipe(path: str | Path, overrides: dict[str, Any] | None = None) -> Recipe:
    """Read and validate a recipe YAML file; `overrides` are applied as top-level keys first."""
    path = Path(path)
    data = _load_yaml(_read_bounded(path), str(path), RecipeError)
    if overrides and isinstance(data, dict):
        data = {**data, **overrides}
    return parse_recipe(data, str(path))


def _read_bounded(path: Path) -> bytes:
    """The file's bytes (PyYAML detects UTF-8/16 and names bad bytes); at most MAX_RECIPE_BYTES,
    read without first loading a file of any size (a recipe pointed at a video, /dev/zero)."""
    try:
        with path.open("rb") as f:
            data = f.read(MAX_RECIPE_BYTES + 1)
    except OSError as exc:
        raise RecipeError(f"{path}: cannot read recipe ({exc.strerror})") from exc
    if len(data) > MAX_RECIPE_BYTES:
        raise RecipeError(f"{path}: <top level>: expected a recipe of at most {MAX_RECIPE_BYTES} "
                          f"bytes; this file is larger")
    return data
