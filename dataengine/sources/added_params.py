"""Parameters added to a source after recipes using it were written.

A resolved recipe holds every source parameter with its default filled in, and the recipe hash is
taken over that: a new parameter would change the hash of every existing recipe of the source, so
a build folder could no longer be resumed and every sample's provenance would change. Parameters
named in `added_params` are left out of the dump while they hold their default; a recipe that
sets one records it (and is, rightly, a different recipe).
"""

from __future__ import annotations

from typing import ClassVar

from pydantic import model_serializer

from .base import SourceParams


class AddedParams(SourceParams):
    added_params: ClassVar[tuple[str, ...]] = ()

    @model_serializer(mode="wrap")
    def _leave_out_defaults(self, handler):
        data = handler(self)
        fields = type(self).model_fields
        for name in self.added_params:
            if name in data and getattr(self, name) == fields[name].default:
                del data[name]
        return data
