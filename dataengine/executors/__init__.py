"""Executors run tasks; the pipeline never imports them. See executors/base.py."""

from .base import Executor, make_executor

__all__ = ["Executor", "make_executor"]
