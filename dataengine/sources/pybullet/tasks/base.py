"""What a task is: a randomised initial state, a scripted expert, a success predicate, instructions."""

from __future__ import annotations

import numpy as np
import pybullet as p

from .. import randomization as rz


class NoFreePlace(RuntimeError):
    """The sampled layout left no room for an object: the attempt is redrawn with another seed."""


class Task:
    name: str = ""
    description: str = ""
    instructions: tuple[str, ...] = ()
    # Where the task may put its objects: x, y ranges on the table (metres, world frame).
    X_RANGE, Y_RANGE = (-0.1, 0.2), (-0.2, 0.2)

    def __init__(self, cid, scene, robot, rng: np.random.Generator, rand: rz.Randomization):
        self.cid, self.scene, self.robot, self.rng, self.rand = cid, scene, robot, rng, rand
        self.occupied: list[tuple[np.ndarray, float]] = []   # (xy, radius) footprints
        self.scale = rz.object_scale(rng, rand)

    def build(self) -> None:
        raise NotImplementedError

    def expert(self, run) -> None:
        raise NotImplementedError

    def success(self) -> bool:
        raise NotImplementedError

    def on_step(self) -> None:
        """Called after every physics step (for predicates about something that happened)."""

    def extra(self) -> dict:
        return {}

    # -- helpers -----------------------------------------------------------------------------
    def colour(self, nominal) -> tuple:
        return rz.object_rgba(self.rng, self.rand, nominal)

    def place(self, radius: float, x_range=None, y_range=None, tries: int = 200) -> np.ndarray:
        """A free table position (xy) for a footprint of `radius`, recorded as occupied."""
        xr, yr = x_range or self.X_RANGE, y_range or self.Y_RANGE
        for _ in range(tries):
            xy = np.array([self.rng.uniform(*xr), self.rng.uniform(*yr)])
            if all(np.linalg.norm(xy - c) > radius + r + 0.01 for c, r in self.occupied):
                self.occupied.append((xy, radius))
                return xy
        raise NoFreePlace(f"{self.name}: no free place for an object of radius {radius}")

    def pos(self, uid: int) -> np.ndarray:
        return np.array(p.getBasePositionAndOrientation(uid, physicsClientId=self.cid)[0])

    def orn(self, uid: int) -> np.ndarray:
        return np.array(p.getBasePositionAndOrientation(uid, physicsClientId=self.cid)[1])

    def yaw(self, uid: int) -> float:
        return float(p.getEulerFromQuaternion(self.orn(uid))[2])

    def resting(self, uid: int, tol: float = 0.05) -> bool:
        lin, ang = p.getBaseVelocity(uid, physicsClientId=self.cid)
        return float(np.linalg.norm(lin)) < tol and float(np.linalg.norm(ang)) < 4 * tol
