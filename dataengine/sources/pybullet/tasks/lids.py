"""Lids: unscrew and remove a jar's lid; take the lid off a saucepan."""

from __future__ import annotations

import numpy as np

from ..robot import top_down
from . import skills
from .base import Task
from .pick import open_box_parts


class OpenJar(Task):
    name = "open_jar"
    description = "Unscrew the lid of a jar (a quarter turn), lift it off and put it on the table."
    instructions = ("open the jar", "unscrew the lid of the jar", "take the lid off the jar",
                    "twist the jar open")

    def build(self):
        self.r, self.h = 0.026 * self.scale, 0.09 * self.scale   # the lid must fit the 8 cm gripper
        self.jar_xy = self.place(0.06)
        self.jar = self.scene.cylinder("jar", self.r, self.h, (*self.jar_xy, self.h / 2),
                                       self.colour((0.6, 0.8, 0.9, 1)))
        self.lid_h = 0.02
        self.lid = self.scene.cylinder("lid", self.r + 0.004, self.lid_h,
                                       (*self.jar_xy, self.h + self.lid_h / 2),
                                       self.colour((0.85, 0.3, 0.3, 1)), mass=0.05)
        self.drop_xy = self.place(0.05)
        self.robot.graspable = [(self.lid, -1, False)]

    def expert(self, run):
        top = np.array([*self.jar_xy, self.h + self.lid_h / 2])
        skills.pick(run, top, 0.0, lift=0.0)
        run.move(skills.up(top, 0.002), top_down(-np.pi / 2), ang_speed=2.0)   # unscrew
        run.move(skills.up(top, 0.15), speed=0.2)
        skills.place(run, np.array([*self.drop_xy, self.lid_h / 2 + 0.004]), -np.pi / 2)

    def success(self):
        c = self.pos(self.lid)
        off = np.linalg.norm(c[:2] - self.jar_xy) > self.r + 0.03
        return bool(off and c[2] < self.lid_h * 1.5 and not self.robot.holding(self.lid))


class LidOff(Task):
    name = "lid_off"
    description = "Take the lid off a saucepan by its knob and hold it up."
    instructions = ("take the lid off the saucepan", "lift the lid off the pan",
                    "remove the saucepan lid", "grab the knob and lift the lid")

    def build(self):
        self.inner, self.height = 0.06 * self.scale, 0.06
        self.pan_xy = self.place(0.09)
        self.pan = self.scene.compound("saucepan", open_box_parts(self.inner, self.inner, self.height, 0.008),
                                       (*self.pan_xy, 0), self.colour((0.25, 0.25, 0.28, 1)))
        half = self.inner + 0.012
        parts = [((half, half, 0.004), (0, 0, 0.004)), ((0.008, 0.008, 0.012), (0, 0, 0.02))]
        self.lid = self.scene.compound("lid", parts, (*self.pan_xy, self.height),
                                       self.colour((0.7, 0.7, 0.75, 1)), mass=0.1)
        self.robot.graspable = [(self.lid, -1, False)]

    def expert(self, run):
        knob = self.pos(self.lid) + np.array([0, 0, 0.024])
        skills.pick(run, knob, skills.grasp_yaw(self.yaw(self.lid)), lift=0.18)
        run.hold(20)

    def success(self):
        return bool(self.pos(self.lid)[2] > self.height + 0.1)
