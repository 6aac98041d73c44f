"""Annotators add modalities to an Episode (depth, normals, flow). See annotators/base.py."""

from .base import Annotator, AnnotatorParams, make_annotator

__all__ = ["Annotator", "AnnotatorParams", "make_annotator"]
