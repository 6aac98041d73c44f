"""One simulated attempt: the scene, robot, task and recorded run that rendering reads."""

from __future__ import annotations

from dataclasses import dataclass

from .cameras import CameraSpec
from .controller import Runner
from .normals import ShapeCache
from .randomization import Appearance
from .robot import Panda
from .scene import Scene
from .tasks.base import Task


@dataclass
class World:
    cid: int                        # the PyBullet client
    task_name: str
    scene: Scene
    robot: Panda
    task: Task
    run: Runner                     # the program's recorded snapshots
    look: Appearance                # sampled lights, colours, textures
    cameras: list[CameraSpec]       # the selected cameras, in CAMERA_NAMES order
    instruction: str
    success: bool = False           # the task's predicate, judged at rest after the program
    _shapes: ShapeCache | None = None

    @property
    def shapes(self) -> ShapeCache:
        """Primitive shapes of every link, shared by all cameras of the attempt (built once)."""
        if self._shapes is None:
            self._shapes = ShapeCache(self.cid)
        return self._shapes
