"""The task suite: name -> Task class, in the order `dataengine tasks` lists them."""

from __future__ import annotations

from .base import Task
from .pick import PickAndPlace

_ALL: list[type[Task]] = [PickAndPlace]
TASKS: dict[str, type[Task]] = {cls.name: cls for cls in _ALL}
