"""The source interface.

A source class has:
- `Params`: a pydantic model of its recipe parameters (validated when the recipe loads);
- `__init__(self, params, name)`; it must be cheap and picklable: open simulators, files and models
  lazily in `episode()`, because the executor ships sources to worker processes;
- `episode(self, index, seed) -> Episode`: deterministic in (params, index, seed);
- optionally `num_episodes(self) -> int | None` for sources whose size is fixed by their input
  (a folder of videos); None means the recipe's `episodes` decides;
- optionally `close()`.
"""

from __future__ import annotations

from typing import ClassVar, Protocol, runtime_checkable

from pydantic import BaseModel, ConfigDict

from ..episode import Episode


class SourceParams(BaseModel):
    """Base for source parameter models: unknown keys are errors."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    # parameters added after recipes were published: at their default they are left out of a resolved
    # recipe (recipe._resolved), so those recipes keep their content hash and their builds resume
    identity_neutral_defaults: ClassVar[tuple[str, ...]] = ()


@runtime_checkable
class Source(Protocol):
    Params: ClassVar[type[SourceParams]]
    name: str

    def episode(self, index: int, seed: int) -> Episode: ...


def make_source(type_name: str, name: str, params: dict | SourceParams) -> Source:
    """Instantiate a registered source from its type name and (raw or validated) parameters."""
    from ..plugins import load_class

    cls = load_class("source", type_name)
    if not isinstance(params, SourceParams):
        params = cls.Params.model_validate(params)
    return cls(params, name)
