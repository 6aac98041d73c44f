"""The annotator interface.

An annotator class has `Params` (a pydantic model), `__init__(self, params)` (cheap, picklable; load
models lazily), `identity() -> dict` (name, version, weights identity, parameters: stored as
provenance in every sample it touched) and `annotate(self, episode) -> Episode`.
"""

from __future__ import annotations

from typing import ClassVar, Protocol, runtime_checkable

from pydantic import BaseModel, ConfigDict

from ..episode import Episode


class AnnotatorParams(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


@runtime_checkable
class Annotator(Protocol):
    Params: ClassVar[type[AnnotatorParams]]

    def identity(self) -> dict: ...

    def annotate(self, episode: Episode) -> Episode: ...


def make_annotator(type_name: str, params: dict | AnnotatorParams) -> Annotator:
    from ..plugins import load_class

    cls = load_class("annotator", type_name)
    if not isinstance(params, AnnotatorParams):
        params = cls.Params.model_validate(params)
    return cls(params)
