"""Upper bounds on what a recipe (or `dataengine annotate`) may ask for, and bounded echoes of input.

The limits are far above any real build and far below what exhausts a machine: they exist so that a
typo or a hostile file (`height: 100000000`) fails at validation, before a single frame is decoded
or a unit is planned, instead of as an out-of-memory kill minutes later. They apply to the
conventional parameter names of every source (built-in or plug-in), so a plug-in that takes
`height` or `num_frames` is bounded the same way.
"""

from __future__ import annotations

import math
import reprlib
from typing import Any

MAX_EPISODES = 1_000_000        # per source (`sources[i].episodes`)
MAX_FRAMES = 10_000             # frames per episode: frames, num_frames, max_frames, min_frames
MAX_IMAGE_SIDE = 4096           # pixels: height, width, resize_short, each side of resize / crop
MAX_FPS = 1000.0                # frames per second: fps, source_fps
MAX_RECIPE_BYTES = 1 << 20      # a recipe file is a hand-written config, not data
MAX_RECIPE_NODES = 100_000      # values in a recipe after YAML aliases are expanded
MAX_RECIPE_DEPTH = 50           # nesting of mappings and lists

FRAME_KEYS = ("frames", "num_frames", "max_frames", "min_frames")
SIDE_KEYS = ("height", "width", "resize_short")
PAIR_KEYS = ("resize", "crop")
FPS_KEYS = ("fps", "source_fps")

_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 60
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 6
_REPR.maxlevel = 3


def short_repr(value: Any) -> str:
    """repr() that stays short whatever the value: error messages must never print an expanded
    alias bomb or a megabyte string back at the user (reprlib stops at each limit, so the cost is
    bounded too, unlike repr() followed by truncation)."""
    return _REPR.repr(value)


def clip(text: str, limit: int = 500) -> str:
    """Text from elsewhere (an exception, a validator's message) cut to `limit` characters."""
    return text if len(text) <= limit else text[:limit] + f"... ({len(text) - limit} more characters)"


def source_param_problems(params: dict[str, Any]) -> list[tuple[str, str]]:
    """(key, what was expected) for each conventional size/length parameter over its bound."""
    problems = []
    for key, value in params.items():
        expected = _bound_for(key, value)
        if expected:
            problems.append((key, f"{expected} (got {short_repr(value)})"))
    return problems


def _bound_for(key: str, value: Any) -> str | None:
    if key in FRAME_KEYS and _over(value, MAX_FRAMES):
        return f"at most {MAX_FRAMES} frames per episode"
    if key in SIDE_KEYS and _over(value, MAX_IMAGE_SIDE):
        return f"at most {MAX_IMAGE_SIDE} pixels"
    if key in PAIR_KEYS and isinstance(value, (list, tuple)) and any(_over(v, MAX_IMAGE_SIDE) for v in value):
        return f"(H, W) with each side at most {MAX_IMAGE_SIDE} pixels"
    if key in FPS_KEYS and _over(value, MAX_FPS):
        return f"at most {MAX_FPS:g} frames per second"
    return None


def _over(value: Any, bound: float) -> bool:
    # bool is an int subclass; a flag named like a size is not a size
    return isinstance(value, (int, float)) and not isinstance(value, bool) and (
        not math.isfinite(value) or value > bound)


def bounded_int(low: int, high: int, what: str):
    """An argparse `type` accepting integers in [low, high]; anything else is a usage error (exit 2)
    raised while parsing, before any input is looked at."""
    import argparse

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {short_repr(text)}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected {what} from {low} to {high}, got {value}")
        return value

    parse.__name__ = "integer"   # argparse names the type in its own messages
    return parse
