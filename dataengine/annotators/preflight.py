"""Checks that run before a build writes anything: every annotator that can tell whether it is
ready (an estimator's weights folder exists and holds what loading needs) is asked first, so a
wrong weights folder stops the command in a second with exit status 2, naming the annotator, the
folder and the files expected, instead of after the first episode."""

from __future__ import annotations

from ..errors import InputError
from .base import make_annotator


def check_annotators(recipe) -> None:
    for i, cfg in enumerate(recipe.annotators):
        annotator = make_annotator(cfg.type, cfg.params)
        check = getattr(annotator, "check_ready", None)
        if check is None:
            continue
        try:
            check()
        except InputError as exc:
            raise InputError(f"recipe {recipe.name}: annotators[{i}] ({cfg.type}): {exc}") from None
