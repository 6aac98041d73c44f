"""The task suite: name -> Task class, in the order `dataengine tasks` lists them."""

from __future__ import annotations

from .articulated import CloseBox, OpenDrawer, OpenMicrowave, PushButton
from .base import Task
from .knife import PutKnife
from .lids import LidOff, OpenJar
from .pick import PickAndPlace, PutInHolder, StackBlocks, TakeOffScale
from .tools import SweepToDustpan, WaterPlants

_ALL: list[type[Task]] = [PickAndPlace, StackBlocks, PutInHolder, TakeOffScale, OpenJar, LidOff,
                          OpenDrawer, OpenMicrowave, CloseBox, PushButton, SweepToDustpan, WaterPlants,
                          PutKnife]
TASKS: dict[str, type[Task]] = {cls.name: cls for cls in _ALL}
# Tasks whose expert does not yet reach the success target stay out of the default task list.
DEFAULT_TASKS: list[str] = [n for n, c in TASKS.items() if not getattr(c, "experimental", False)]
