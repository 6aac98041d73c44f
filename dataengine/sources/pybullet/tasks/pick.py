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


class StackBlocks(Task):
    name = "stack_blocks"
    description = "Stack two or three cubes on top of a base cube."
    instructions = ("stack the blocks", "put the cubes on top of each other",
                    "build a tower with the blocks", "stack the blocks on the first one")

    def build(self):
        self.half = 0.02 * self.scale
        n = 3 if self.rng.random() < 0.5 else 2
        s = self.half
        self.blocks = []
        for i in range(n):
            xy = self.place(0.05)
            yaw = self.rng.uniform(-0.6, 0.6)
            self.blocks.append(self.scene.box(
                f"block_{i}", (s, s, s), (*xy, s), self.colour((0.2 + 0.3 * i, 0.3, 0.8 - 0.3 * i, 1)),
                mass=0.1, orn=p.getQuaternionFromEuler([0, 0, yaw])))
        self.robot.graspable = [(b, -1, False) for b in self.blocks[1:]]

    def expert(self, run):
        base = self.pos(self.blocks[0])
        for level, b in enumerate(self.blocks[1:], start=1):
            skills.pick(run, self.pos(b), skills.grasp_yaw(self.yaw(b)))
            target = np.array([base[0], base[1], self.half * (2 * level + 1) + 0.004])
            skills.place(run, target, skills.grasp_yaw(self.yaw(self.blocks[0])))

    def success(self):
        base = self.pos(self.blocks[0])
        for level, b in enumerate(self.blocks[1:], start=1):
            c = self.pos(b)
            if np.linalg.norm(c[:2] - base[:2]) > self.half or \
                    abs(c[2] - self.half * (2 * level + 1)) > 0.5 * self.half or self.robot.holding(b):
                return False
        return True

    def extra(self):
        return {"num_blocks": len(self.blocks)}


def open_box_parts(inner_half_x, inner_half_y, height, wall):
    """Parts of an open-top box (bottom + four walls) for Scene.compound, origin at the bottom."""
    hx, hy, t = inner_half_x, inner_half_y, wall / 2
    return [((hx + wall, hy + wall, t), (0, 0, t)),
            ((t, hy + wall, height / 2), (hx + t, 0, height / 2)),
            ((t, hy + wall, height / 2), (-hx - t, 0, height / 2)),
            ((hx, t, height / 2), (0, hy + t, height / 2)),
            ((hx, t, height / 2), (0, -hy - t, height / 2))]


class PutInHolder(Task):
    name = "put_in_holder"
    description = "Pick up a small block and drop it into an open holder."
    instructions = ("put the block into the holder", "place the item in the container",
                    "drop the block into the box", "put the object in the holder")

    def build(self):
        s = 0.016 * self.scale
        self.half = s
        self.item = self.scene.box("item", (s, s, 1.4 * s), (*self.place(0.04), 1.4 * s),
                                   self.colour((0.9, 0.6, 0.1, 1)), mass=0.08)
        self.inner, self.height = 0.045 * self.scale, 0.06
        self.holder_xy = self.place(self.inner + 0.05)
        self.holder = self.scene.compound("holder", open_box_parts(self.inner, self.inner, self.height, 0.008),
                                          (*self.holder_xy, 0), self.colour((0.3, 0.3, 0.35, 1)))
        self.robot.graspable = [(self.item, -1, False)]

    def expert(self, run):
        skills.pick(run, self.pos(self.item), skills.grasp_yaw(self.yaw(self.item)), lift=0.2)
        skills.place(run, np.array([*self.holder_xy, self.height + 0.03]))

    def success(self):
        c = self.pos(self.item)
        inside = np.all(np.abs(c[:2] - self.holder_xy) < self.inner)
        return bool(inside and c[2] < self.height and not self.robot.holding(self.item))


class TakeOffScale(Task):
    name = "take_off_scale"
    description = "Take the item off the weighing scale and put it on the table."
    instructions = ("take the item off the scale", "remove the object from the scale",
                    "lift the block off the weighing scale", "clear the scale")

    def build(self):
        self.scale_half, self.scale_h = 0.065, 0.03
        self.scale_xy = self.place(0.09)
        parts = [((self.scale_half, self.scale_half, self.scale_h / 2 - 0.004), (0, 0, self.scale_h / 2 - 0.004)),
                 ((self.scale_half - 0.008, self.scale_half - 0.008, 0.004), (0, 0, self.scale_h - 0.004))]
        self.scale_body = self.scene.compound("scale", parts, (*self.scale_xy, 0),
                                              self.colour((0.8, 0.8, 0.82, 1)))
        s = 0.02 * self.scale
        self.half = s
        off = self.rng.uniform(-0.02, 0.02, 2)
        self.item = self.scene.box("item", (s, s, s), (*(self.scale_xy + off), self.scale_h + s),
                                   self.colour((0.2, 0.5, 0.9, 1)), mass=0.1,
                                   orn=p.getQuaternionFromEuler([0, 0, self.rng.uniform(-0.5, 0.5)]))
        self.drop_xy = self.place(0.05)
        self.robot.graspable = [(self.item, -1, False)]

    def expert(self, run):
        skills.pick(run, self.pos(self.item), skills.grasp_yaw(self.yaw(self.item)))
        skills.place(run, np.array([*self.drop_xy, self.half + 0.004]))

    def on_scale(self) -> bool:
        c = self.pos(self.item)
        return bool(np.all(np.abs(c[:2] - self.scale_xy) < self.scale_half + self.half))

    def success(self):
        c = self.pos(self.item)
        return bool(not self.on_scale() and c[2] < 2 * self.half and not self.robot.holding(self.item))
