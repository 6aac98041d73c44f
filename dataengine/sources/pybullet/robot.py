"""Franka Panda (pybullet_data) under position control, steered by inverse kinematics.

Grasping follows RLBench: when the gripper closes, an object touching both fingers is attached to the
hand (a fixed constraint; a point-to-point one for handles of articulated parts, so the part may
turn about its joint). This keeps scripted experts reliable without tuning friction, and a policy
still has to bring the open fingers around the object and close them to grasp anything.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

ARM = list(range(7))
FINGERS = [9, 10]
EE_LINK = 11                      # panda_grasptarget: between the finger tips
HAND_LINK = 8
BASE_POS = (-0.55, 0.0, 0.0)
HOME = [0.0, -0.35, 0.0, -2.3, 0.0, 1.95, 0.785]
FINGER_OPEN, FINGER_CLOSED = 0.04, 0.0
ARM_FORCE = [87.0] * 4 + [12.0] * 3
LOWER = [-2.9, -1.76, -2.9, -3.07, -2.9, -0.017, -2.9]
UPPER = [2.9, 1.76, 2.9, -0.07, 2.9, 3.75, 2.9]
STATE_NAMES = [f"panda_joint{i + 1}" for i in range(7)] + \
    ["panda_finger_joint1", "panda_finger_joint2", "gripper_closed"]


class Panda:
    def __init__(self, cid: int, scene):
        self.cid = cid
        self.uid = p.loadURDF("franka_panda/panda.urdf", BASE_POS, useFixedBase=True,
                              flags=p.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT, physicsClientId=cid)
        scene.register(self.uid, "robot")
        for j, q in enumerate(HOME):
            p.resetJointState(self.uid, j, q, physicsClientId=cid)
        for j in FINGERS:
            p.resetJointState(self.uid, j, FINGER_OPEN, physicsClientId=cid)
            p.changeDynamics(self.uid, j, lateralFriction=1.5, physicsClientId=cid)
        self.gripper_closed = False
        self.attached: tuple[int, int, int] | None = None   # (constraint, body, link)
        self.target_pos, self.target_orn = self.ee_pose()
        self.graspable: list[tuple[int, int, bool]] = []     # (body, link, articulated)
        self.command(self.target_pos, self.target_orn)

    # -- reading -----------------------------------------------------------------------------
    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        s = p.getLinkState(self.uid, EE_LINK, computeForwardKinematics=True, physicsClientId=self.cid)
        return np.array(s[4]), np.array(s[5])

    def hand_pose(self):
        s = p.getLinkState(self.uid, HAND_LINK, computeForwardKinematics=True,
                           physicsClientId=self.cid)
        return np.array(s[4]), np.array(s[5])

    def joints(self) -> np.ndarray:
        states = p.getJointStates(self.uid, ARM + FINGERS, physicsClientId=self.cid)
        return np.array([s[0] for s in states])

    def joint_velocities(self) -> np.ndarray:
        states = p.getJointStates(self.uid, ARM + FINGERS, physicsClientId=self.cid)
        return np.array([s[1] for s in states])

    def state(self) -> np.ndarray:
        return np.concatenate([self.joints(), [float(self.gripper_closed)]])

    # -- commanding --------------------------------------------------------------------------
    def command(self, pos, orn) -> None:
        """Drive the arm towards the IK solution of an end-effector pose (one control step)."""
        self.target_pos, self.target_orn = np.asarray(pos, float), np.asarray(orn, float)
        q = p.calculateInverseKinematics(
            self.uid, EE_LINK, list(pos), list(orn), lowerLimits=LOWER, upperLimits=UPPER,
            jointRanges=[u - lo for lo, u in zip(LOWER, UPPER)], restPoses=HOME,
            maxNumIterations=60, residualThreshold=1e-5, physicsClientId=self.cid)
        p.setJointMotorControlArray(self.uid, ARM, p.POSITION_CONTROL, targetPositions=q[:7],
                                    forces=ARM_FORCE, positionGains=[0.3] * 7,
                                    physicsClientId=self.cid)
        if self.attached is None:   # a holding gripper keeps its fingers where they stopped
            f = FINGER_CLOSED if self.gripper_closed else FINGER_OPEN
            p.setJointMotorControlArray(self.uid, FINGERS, p.POSITION_CONTROL, targetPositions=[f, f],
                                        forces=[40.0, 40.0], physicsClientId=self.cid)

    def set_gripper(self, closed: bool) -> None:
        self.gripper_closed = bool(closed)
        if not closed:
            self.release()

    # -- grasping ----------------------------------------------------------------------------
    def try_attach(self) -> bool:
        """Attach a graspable object that both fingers touch (after the gripper has closed)."""
        if self.attached is not None or not self.gripper_closed:
            return self.attached is not None
        for body, link, articulated in self.graspable:
            if all(self._touching(f, body, link) for f in FINGERS):
                self._attach(body, link, articulated)
                return True
        return False

    def _touching(self, finger, body, link, dist=0.004) -> bool:
        pts = p.getClosestPoints(self.uid, body, dist, linkIndexA=finger, linkIndexB=link,
                                 physicsClientId=self.cid)
        return len(pts) > 0

    def _attach(self, body, link, articulated) -> None:
        ee_pos, ee_orn = self.ee_pose()
        if link < 0:
            b_pos, b_orn = p.getBasePositionAndOrientation(body, physicsClientId=self.cid)
        else:
            s = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=self.cid)
            b_pos, b_orn = s[4], s[5]
        inv_pos, inv_orn = p.invertTransform(ee_pos, ee_orn)
        rel_pos, rel_orn = p.multiplyTransforms(inv_pos, inv_orn, b_pos, b_orn)
        # The child frame: where the grasp point sits in the object's (link's) frame.
        inv_b = p.invertTransform(b_pos, b_orn)
        child_pos, _ = p.multiplyTransforms(*inv_b, ee_pos, ee_orn)
        kind = p.JOINT_POINT2POINT if articulated else p.JOINT_FIXED
        c = p.createConstraint(self.uid, EE_LINK, body, link, kind, (0, 0, 0),
                               (0, 0, 0) if articulated else rel_pos, child_pos if articulated else (0, 0, 0),
                               parentFrameOrientation=(0, 0, 0, 1) if articulated else rel_orn,
                               physicsClientId=self.cid)
        p.changeConstraint(c, maxForce=300, physicsClientId=self.cid)
        fingers = self.joints()[7:]
        p.setJointMotorControlArray(self.uid, FINGERS, p.POSITION_CONTROL, targetPositions=list(fingers),
                                    forces=[40.0, 40.0], physicsClientId=self.cid)
        self.attached = (c, body, link)

    def release(self) -> None:
        if self.attached is not None:
            p.removeConstraint(self.attached[0], physicsClientId=self.cid)
            self.attached = None

    def holding(self, body: int, link: int = -1) -> bool:
        return self.attached is not None and self.attached[1:] == (body, link)


def top_down(yaw: float = 0.0) -> np.ndarray:
    """Gripper pointing straight down, fingers closing along the world axis rotated by yaw."""
    return np.array(p.getQuaternionFromEuler([np.pi, 0.0, yaw]))

