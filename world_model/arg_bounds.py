"""Bounds of the world-model verbs' numeric and text options, checked while argv is parsed (argparse
`type=` functions): `--frames 100000`, `--steps 100000` or `--seed 2**70` end in a usage error,
exit 2, before a model is loaded or anything is allocated.

The limits are far above any real use (the paper samples 49 frames with 50 steps) and far below
what exhausts a machine. Seeds are 32-bit (they also name sampled clips: `<key>-s<seed>`).
"""

from __future__ import annotations

import argparse
import math

from .text_input import TextInputError, check_text

MAX_FRAMES = 257            # frames to generate (the paper's clips: 49)
MAX_STEPS = 1000            # sampling steps: the schedules are trained on 1000 timesteps
MAX_SEED = 2**32 - 1
MAX_SEEDS = 100             # `sample --seeds`: sampled futures per clip
MAX_SAMPLES_PER_CLIP = 100  # `evaluate --samples-per-clip` (paper: 10)
MAX_CLIPS = 1_000_000       # `--samples`, `--clips`: caps on how many clips are read
MAX_METRES = 1e4            # `--near`, `--far`
MAX_EPISODES = 100_000      # `policy evaluate --episodes`, per task


def int_in(low: int, high: int):
    """An argparse type: an integer from `low` to `high`."""
    def parse(text: str) -> int:
        try:
            value = int(text, 10)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text[:40]!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected an integer from {low} to {high}, got "
                                             f"{text if len(text) <= 40 else text[:40] + '...'}")
        return value
    parse.__name__ = "integer"     # argparse names the type in its messages
    return parse


def metres(text: str) -> float:
    """An argparse type: a distance in metres, finite, above 0, at most MAX_METRES."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected metres (a number), got {text[:40]!r}") from None
    if not (math.isfinite(value) and 0 < value <= MAX_METRES):
        raise argparse.ArgumentTypeError(f"expected metres above 0 and at most {MAX_METRES:g}, got {text[:40]}")
    return value


def text(value: str) -> str:
    """An argparse type: UTF-8 text (argv bytes that are not UTF-8 arrive as lone surrogates)."""
    try:
        return check_text(value, "")
    except TextInputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def distinct(values: list, option: str) -> list:
    """A list option without repeats (two equal seeds would write two samples under one key)."""
    seen = set()
    for v in values:
        if v in seen:
            raise TextInputError(f"{option}: {v} given twice")
        seen.add(v)
    return values
