"""Articulated objects: open a drawer, open a microwave door, close a box lid, push a button.

The expert grasps a handle (a point-to-point attachment, so the part turns freely about its joint)
and moves the hand along the path the handle must take: a line for a drawer, an arc about the hinge
for doors and lids.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from .. import urdfs
from ..robot import top_down
from . import skills
from .base import Task


class _Articulated(Task):
    joint = 0

    def angle(self) -> float:
        return float(p.getJointState(self.body, self.joint, physicsClientId=self.cid)[0])

    def set_angle(self, q: float) -> None:
        p.resetJointState(self.body, self.joint, q, physicsClientId=self.cid)

    def link_point(self, local) -> np.ndarray:
        s = p.getLinkState(self.body, self.joint, computeForwardKinematics=True, physicsClientId=self.cid)
        return np.array(p.multiplyTransforms(s[4], s[5], local, (0, 0, 0, 1))[0])

    def hinge(self) -> np.ndarray:
        return np.array(p.getLinkState(self.body, self.joint, computeForwardKinematics=True,
                                       physicsClientId=self.cid)[4])

    def arc(self, run, point, axis, dtheta, n=12, speed=0.2) -> None:
        """Move the hand (holding `point`) around the hinge axis by dtheta, in n straight pieces."""
        h = self.hinge()
        pts = [h + Rotation.from_rotvec(np.asarray(axis) * dtheta * k / n).apply(point - h)
               for k in range(1, n + 1)]
        run.path(pts, speed=speed)


class OpenDrawer(_Articulated):
    name = "open_drawer"
    description = "Grasp the drawer's handle and pull the drawer open."
    instructions = ("open the drawer", "pull the drawer open", "slide the drawer out",
                    "grab the handle and open the drawer")
    X_RANGE, Y_RANGE = (0.12, 0.2), (-0.15, 0.15)

    def build(self):
        self.w, self.d, self.h = 0.26 * self.scale, 0.2, 0.11
        self.travel = 0.18
        xy = self.place(0.17)
        path = urdfs.drawer_cabinet(self.w, self.d, self.h, self.travel)
        self.body = self.scene.urdf("cabinet", path, (*xy, 0))
        for link, rgba in ((-1, (0.6, 0.45, 0.3, 1)), (0, (0.8, 0.7, 0.55, 1))):
            p.changeVisualShape(self.body, link, rgbaColor=self.colour(rgba), physicsClientId=self.cid)
        self.handle_local = (-0.045, 0, self.h / 2 - 0.012 - 0.02)
        self.robot.graspable = [(self.body, self.joint, True)]

    def expert(self, run):
        handle = self.link_point(self.handle_local)
        skills.pick(run, handle, np.pi / 2, lift=0.0)
        run.move(handle + np.array([-0.15, 0, 0]), speed=0.15)
        run.gripper(False)
        run.move(skills.up(handle + np.array([-0.15, 0, 0]), 0.1))

    def success(self):
        return self.angle() > 0.1


class OpenMicrowave(_Articulated):
    name = "open_microwave"
    description = "Grasp the microwave door's handle and swing the door open."
    instructions = ("open the microwave", "open the microwave door", "swing the door open",
                    "pull the microwave door open")
    X_RANGE, Y_RANGE = (0.15, 0.22), (-0.15, 0.05)

    def build(self):
        self.w, self.d, self.h = 0.28 * self.scale, 0.24, 0.18
        xy = self.place(0.19)
        self.body = self.scene.urdf("microwave", urdfs.hinged_door(self.w, self.d, self.h), (*xy, 0),
                                    joint_friction=0.5)
        for link, rgba in ((-1, (0.85, 0.85, 0.85, 1)), (0, (0.2, 0.2, 0.22, 1))):
            p.changeVisualShape(self.body, link, rgbaColor=self.colour(rgba), physicsClientId=self.cid)
        self.handle_local = (-0.045, self.w - 0.03, self.h / 2 + 0.015)
        self.robot.graspable = [(self.body, self.joint, True)]

    def expert(self, run):
        handle = self.link_point(self.handle_local)
        skills.pick(run, handle, 0.0, lift=0.0)
        self.arc(run, handle, (0, 0, 1), 1.25)
        run.gripper(False)
        run.move(skills.up(run.robot.ee_pose()[0], 0.1))

    def success(self):
        return self.angle() > 1.0


class CloseBox(_Articulated):
    name = "close_box"
    description = "Grasp the open lid of a box and swing it shut."
    instructions = ("close the box", "shut the lid of the box", "close the lid",
                    "put the lid down on the box")
    X_RANGE, Y_RANGE = (-0.06, 0.05), (-0.15, 0.15)   # the open lid sticks out far (+x)

    def build(self):
        self.w, self.d, self.h = 0.18 * self.scale, 0.14, 0.09
        xy = self.place(0.14)
        self.body = self.scene.urdf("box", urdfs.box_with_lid(self.w, self.d, self.h), (*xy, 0))
        for link, rgba in ((-1, (0.55, 0.35, 0.2, 1)), (0, (0.7, 0.45, 0.25, 1))):
            p.changeVisualShape(self.body, link, rgbaColor=self.colour(rgba), physicsClientId=self.cid)
        self.set_angle(self.rng.uniform(1.75, 1.95))
        self.handle_local = (-self.d - 0.012, 0, 0.012)
        self.robot.graspable = [(self.body, self.joint, True)]

    def expert(self, run):
        handle = self.link_point(self.handle_local)
        skills.pick(run, handle, np.pi / 2, lift=0.0)
        self.arc(run, handle, (0, -1, 0), self.angle() - 0.02, n=14, speed=0.15)
        run.gripper(False)
        run.move(skills.up(run.robot.ee_pose()[0], 0.1))

    def success(self):
        return self.angle() < 0.1


class PushButton(_Articulated):
    name = "push_button"
    description = "Press the button down with the closed gripper."
    instructions = ("push the button", "press the button", "push down on the button",
                    "press the red button")

    def build(self):
        self.size, self.travel = 0.03 * self.scale, 0.012
        xy = self.place(0.05)
        self.body = self.scene.urdf("button", urdfs.button(self.size, self.travel), (*xy, 0))
        p.changeVisualShape(self.body, -1, rgbaColor=self.colour((0.3, 0.3, 0.3, 1)), physicsClientId=self.cid)
        p.changeVisualShape(self.body, 0, rgbaColor=self.colour((0.9, 0.1, 0.1, 1)), physicsClientId=self.cid)
        # the spring: a weak motor holding the cap up, which the arm easily overcomes
        p.setJointMotorControl2(self.body, 0, p.POSITION_CONTROL, targetPosition=0, force=4.0,
                                physicsClientId=self.cid)
        self.pressed = False
        self.robot.graspable = []

    def on_step(self):
        self.pressed = self.pressed or self.angle() < -0.7 * self.travel

    def expert(self, run):
        top = self.link_point((0, 0, 0.02))
        run.gripper(True, steps=30)
        run.move(skills.up(top, 0.08), top_down(0.0))
        run.move(skills.up(top, -0.002), speed=0.08)
        run.hold(20)
        run.move(skills.up(top, 0.08), speed=0.2)

    def success(self):
        return bool(self.pressed)
