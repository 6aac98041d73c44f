"""Pick-and-place family: pick and place, stack blocks, put into a holder, take off a scale."""

from __future__ import annotations

import numpy as np
import pybullet as p

from . import skills
from .base import Task


class PickAndPlace(Task):
    name = "pick_and_place"
    description = "Pick up a cube and put it on the round target pad."
    instructions = ("pick up the cube and place it on the target", "put the block on the round pad",
                    "move the cube onto the target", "place the block on the marked spot")

    def build(self):
        s = 0.02 * self.scale
        self.half = s
        xy = self.place(0.05)
        self.cube = self.scene.box("cube", (s, s, s), (*xy, s), self.colour((0.85, 0.2, 0.2, 1)),
                                   mass=0.1, orn=p.getQuaternionFromEuler([0, 0, self.rng.uniform(-1, 1)]))
        self.pad_r = 0.05 * self.scale
        self.pad_xy = self.place(self.pad_r + 0.03)
        self.pad = self.scene.cylinder("target", self.pad_r, 0.004, (*self.pad_xy, 0.002),
                                       self.colour((0.2, 0.7, 0.3, 1)))
        self.robot.graspable = [(self.cube, -1, False)]

    def expert(self, run):
        c = self.pos(self.cube)
        skills.pick(run, c, skills.grasp_yaw(self.yaw(self.cube)))
        skills.place(run, np.array([*self.pad_xy, 0.004 + self.half + 0.003]))

    def success(self):
        c = self.pos(self.cube)
        on_pad = np.linalg.norm(c[:2] - self.pad_xy) < self.pad_r
        low = c[2] < 0.004 + 2 * self.half
        return bool(on_pad and low and not self.robot.holding(self.cube))
