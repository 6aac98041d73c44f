"""Sources turn a unit of work (episode index + seed) into an Episode. See sources/base.py."""

from .base import Source, SourceParams, make_source

__all__ = ["Source", "SourceParams", "make_source"]
