"""Tool use: sweep dirt into a dustpan with a broom; water a plant by pouring from a cup."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from . import skills
from .base import Task
from .pick import open_box_parts


class SweepToDustpan(Task):
    name = "sweep_to_dustpan"
    description = "Pick up the broom and sweep the dirt into the dustpan."
    instructions = ("sweep the dirt into the dustpan", "use the broom to sweep the dirt up",
                    "brush the crumbs into the dustpan", "sweep the mess into the pan")

    def build(self):
        x0 = self.rng.uniform(0.0, 0.08)
        self.head_y = 0.1
        parts = [((0.07, 0.012, 0.012), (0, 0, 0.012)), ((0.008, 0.1, 0.008), (0, 0.112, 0.008))]
        self.broom = self.scene.compound("broom", parts, (x0, self.head_y, 0.0005),
                                         self.colour((0.6, 0.4, 0.2, 1)), mass=0.2, friction=0.3)
        self.pan_lo = np.array([x0 - 0.09, -0.26])
        self.pan_hi = np.array([x0 + 0.09, -0.14])
        c = (self.pan_lo + self.pan_hi) / 2
        plate = ((0.09, 0.06, 0.001), (0, 0, 0.001))
        walls = [((0.09, 0.004, 0.015), (0, -0.064, 0.015)), ((0.004, 0.06, 0.015), (0.094, 0, 0.015)),
                 ((0.004, 0.06, 0.015), (-0.094, 0, 0.015))]
        self.pan = self.scene.compound("dustpan", [plate, *walls], (*c, 0), self.colour((0.2, 0.5, 0.3, 1)))
        self.occupied += [(np.array([x0, 0.2]), 0.13), (c, 0.11)]
        self.dirt = []
        for i in range(int(self.rng.integers(2, 4))):
            xy = (x0 + self.rng.uniform(-0.04, 0.04), self.rng.uniform(-0.03, 0.03) + 0.012 * i)
            self.dirt.append(self.scene.box(f"dirt_{i}", (0.009,) * 3, (*xy, 0.009),
                                            self.colour((0.35, 0.3, 0.25, 1)), mass=0.01, friction=0.5))
        self.x0 = x0
        self.robot.graspable = [(self.broom, -1, False)]

    def expert(self, run):
        grip = np.array([self.x0, self.head_y + 0.16, 0.008])
        skills.pick(run, grip, np.pi / 2, lift=0.006)
        run.move(grip + np.array([0, -0.26, 0.006]), speed=0.12)
        run.hold(10)
        run.move(grip + np.array([0, -0.22, 0.05]), speed=0.2)

    def success(self):
        for d in self.dirt:
            c = self.pos(d)
            if not (np.all(c[:2] > self.pan_lo) and np.all(c[:2] < self.pan_hi) and c[2] < 0.03):
                return False
        return True

    def extra(self):
        return {"num_dirt": len(self.dirt)}


class WaterPlants(Task):
    name = "water_plants"
    description = "Pick up the watering cup from the side and pour its water into the plant pot."
    instructions = ("water the plant", "pour the water into the plant pot", "water the plants",
                    "pour the cup over the plant")
    TILT = 1.95          # radians of wrist roll (about the horizontal approach axis) when pouring
    CUP_X, CUP_Y = (-0.02, 0.05), (-0.15, 0.15)
    POT_X, POT_Y = (0.1, 0.18), (-0.15, 0.15)

    def build(self):
        self.inner, self.h = 0.024, 0.07
        xy = self.place(0.05, self.CUP_X, self.CUP_Y)
        self.cup = self.scene.compound("cup", open_box_parts(self.inner, self.inner, self.h, 0.006),
                                       (*xy, 0), self.colour((0.2, 0.4, 0.85, 1)), mass=0.15)
        self.pot_inner, self.pot_h = 0.07, 0.05
        self.pot_xy = self.place(0.1, self.POT_X, self.POT_Y)
        self.pot = self.scene.compound("plant_pot", open_box_parts(self.pot_inner, self.pot_inner, self.pot_h, 0.008),
                                       (*self.pot_xy, 0), self.colour((0.55, 0.3, 0.2, 1)))
        self.water = []
        for i in range(5):
            off = np.array([(i % 2) * 0.02 - 0.01, (i // 2 % 2) * 0.02 - 0.01, 0.015 + 0.017 * (i // 4)])
            self.water.append(self.scene.sphere(f"water_{i}", 0.008, (*xy, 0) + off,
                                                (0.3, 0.6, 1.0, 1), mass=0.005))
        self.robot.graspable = [(self.cup, -1, False)]

    def expert(self, run):
        """Side grasp (approach along +x, fingers on the cup's +-y walls), lift, then roll the wrist
        (joint 7 does most of it) so the mouth turns sideways and down over the pot."""
        side = Rotation.from_euler("y", np.pi / 2)          # hand z = world +x, fingers along y
        c = self.pos(self.cup)
        grasp = c + np.array([0.0, 0.0, self.h - 0.022])
        o = side.as_quat()
        run.move(grasp + [-0.12, 0, 0.06], o)
        run.move(grasp + [-0.12, 0, 0], o, speed=0.2)
        run.move(grasp, o, speed=0.15)
        run.gripper(True)
        run.hold(10)
        run.move(grasp + [0, 0, 0.15], o, speed=0.2)
        ee_pos, ee_orn = run.robot.ee_pose()
        mouth_in_ee = Rotation.from_quat(ee_orn).inv().apply(self.pos(self.cup) + [0, 0, self.h] - ee_pos)
        # roll so that the mouth turns to +y: joint 7 then turns away from its upper limit, which
        # the side grasp leaves it near (the cup is held on the pot's -y side when pouring)
        sign = -1.0
        tilted = Rotation.from_rotvec([sign * self.TILT, 0, 0]) * side
        mouth = np.array([*self.pot_xy, self.pot_h + 0.06])
        start = mouth - tilted.apply(mouth_in_ee)
        run.move(start + [0, sign * 0.06, 0.06], o, speed=0.2)
        run.move(start, tilted.as_quat(), speed=0.1, ang_speed=1.2)
        run.hold(120)
        run.move(start + [0, sign * 0.06, 0.06], o, speed=0.15, ang_speed=1.2)

    def poured(self) -> int:
        n = 0
        for w in self.water:
            c = self.pos(w)
            n += bool(np.all(np.abs(c[:2] - self.pot_xy) < self.pot_inner) and c[2] < self.pot_h)
        return n

    def success(self):
        return self.poured() >= 3

    def extra(self):
        return {"water_poured": self.poured()}
