"""Synthetic PyBullet task suite: a Franka Panda, scripted experts, exact depth, normals and masks."""

from __future__ import annotations

from .source import PyBulletSource
from .tasks import TASKS


def describe_tasks() -> list[tuple[str, str]]:
    """(task name, one-line description) for every task, as `dataengine tasks` prints them."""
    return [(name, cls.description) for name, cls in TASKS.items()]


__all__ = ["PyBulletSource", "describe_tasks", "TASKS"]
