"""Runs a robot program in the simulator and records snapshots for later rendering.

Simulating and rendering are separated: the expert runs at the physics rate without rendering, and
every `steps_per_frame` steps the poses of all moving bodies are recorded. Only when the attempt
passes its success predicate are the selected snapshots restored and rendered, so failed attempts
(retried with another seed) cost no rendering.

The program is a sequence of segments (a straight move, a gripper change); where each ends, the
runner records a waypoint: the commanded end-effector pose and gripper state the segment reaches
(holds extend the segment before them). Waypoints are the episode's keyframes (keyframes.py), and
`execute` is the one controller that drives the robot to a waypoint, for the expert's data and for
anything replaying or predicting them (the Gymnasium environment's `step`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation, Slerp

from . import sim

# A turn within this of half a turn goes the way of NEAR_HALF_TURN_AXIS (below)
NEAR_HALF_TURN = 0.35            # radians (20 degrees)
NEAR_HALF_TURN_AXIS = np.array([0.0, 0.0, 1.0])   # world z: counter-clockwise seen from above


def _half_turn_way(q0, q1):
    """The (world-frame) rotation vector of the turn from q0 to q1 that `orientation_path` takes when
    the turn is near half a turn and the shortest way turns about an axis pointing below the horizon,
    else None (the shortest way). Near pi the shortest way's axis flips with a degree's change of
    target, and so does the arm's IK posture: water plants' first move (top-down to side grasp,
    179.99 degrees) put the arm on either of two postures, joint 5 about 335 degrees apart, for
    targets a degree from the expert's."""
    r0, r1 = Rotation.from_quat(q0), Rotation.from_quat(q1)
    v = (r1 * r0.inv()).as_rotvec()                        # world frame, angle <= pi
    angle = float(np.linalg.norm(v))
    if angle < np.pi - NEAR_HALF_TURN or float(v @ NEAR_HALF_TURN_AXIS) >= 0:
        return None
    return -(2 * np.pi - angle) * v / angle                 # the other way round, the same end


def turn_angle(q0, q1) -> float:
    """Radians turned by `orientation_path` from q0 to q1."""
    way = _half_turn_way(q0, q1)
    return (Rotation.from_quat(q0).inv() * Rotation.from_quat(q1)).magnitude() if way is None \
        else float(np.linalg.norm(way))


def orientation_path(q0, q1, s) -> np.ndarray:
    """Quaternions [len(s), 4] from q0 (s = 0) to q1 (s = 1): scipy's slerp (the shortest way),
    except within NEAR_HALF_TURN of half a turn, where the turn goes about the axis with a positive
    component along NEAR_HALF_TURN_AXIS, so that nearby targets turn the same way round."""
    way = _half_turn_way(q0, q1)
    if way is None:
        return Slerp([0, 1], Rotation.from_quat([q0, q1]))(s).as_quat()   # one call: scipy's is costly
    return (Rotation.from_rotvec(np.asarray(s)[:, None] * way) * Rotation.from_quat(q0)).as_quat()


@dataclass
class Snapshot:
    step: int
    joints: np.ndarray          # [9] arm + fingers
    velocities: np.ndarray      # [9]
    gripper_closed: bool
    ee: np.ndarray              # [4,4] world <- grasp target
    hand: tuple                 # (pos, orn) of the hand link (wrist camera mount)
    target: np.ndarray          # [7] this step's command: position, axis-angle, gripper
    waypoint: np.ndarray        # [7] where the segment in force ends (same layout): the action
    bodies: dict                # uid -> (pos, orn, [joint positions])


# The keyframe executor's timing, one law for every segment: with the gripper open, the expert's free
# moves; with it closed (carrying, dragging a handle, pouring), as slow as the expert's careful moves.
EXEC_SPEED_OPEN, EXEC_ANG_SPEED_OPEN = 0.4, 2.0      # m/s, rad/s
EXEC_SPEED_CLOSED, EXEC_ANG_SPEED_CLOSED = 0.15, 1.2


class Runner:
    def __init__(self, cid, scene, robot, steps_per_frame: int, on_step=None):
        self.cid, self.scene, self.robot = cid, scene, robot
        self.steps_per_frame = steps_per_frame
        self.on_step = on_step          # task hook, e.g. latching "the button was pressed"
        self.snapshots: list[Snapshot] = []
        self.t = 0
        self.record = True
        self._moving = None             # bodies that can move (fixed lazily: after the scene is built)
        self.waypoint = self._command()  # [7] the end of the segment in force
        self.waypoints: list[np.ndarray] = []   # recorded segment ends, in order
        self.waypoint_ends: list[int] = []       # the step index just after each one's segment
        self._move_noise: tuple[np.random.Generator, float] | None = None

    def perturb_moves(self, rng: np.random.Generator, sigma_m: float) -> None:
        """From now on, offset every move's target position by N(0, sigma_m) per axis (the expert's
        noise injection: source.PyBulletParams.expert_noise_m); the offset target is the waypoint."""
        self._move_noise = (rng, float(sigma_m))

    # -- low level ---------------------------------------------------------------------------
    def step(self, pos=None, orn=None) -> None:
        r = self.robot
        r.command(r.target_pos if pos is None else pos, r.target_orn if orn is None else orn)
        p.stepSimulation(physicsClientId=self.cid)
        r.try_attach()
        if self.on_step is not None:
            self.on_step()
        if self.record and self.t % self.steps_per_frame == 0:
            self.snapshots.append(self.snapshot())
        self.t += 1

    def snapshot(self) -> Snapshot:
        r = self.robot
        pos, orn = r.ee_pose()
        ee = np.eye(4)
        ee[:3, :3], ee[:3, 3] = Rotation.from_quat(orn).as_matrix(), pos
        return Snapshot(self.t, r.joints(), r.joint_velocities(), r.gripper_closed, ee,
                        r.hand_pose(), self._command(), self.waypoint.copy(),
                        body_states(self.cid, self.moving()))

    def _command(self, pos=None, orn=None, closed=None) -> np.ndarray:
        r = self.robot
        pos = r.target_pos if pos is None else pos
        orn = r.target_orn if orn is None else orn
        closed = r.gripper_closed if closed is None else closed
        return np.concatenate([pos, Rotation.from_quat(orn).as_rotvec(), [float(closed)]])

    # -- waypoints ---------------------------------------------------------------------------
    def _begin(self, pos, orn, closed) -> None:
        """A segment towards (pos, orn, closed) starts; the same command again extends the last one."""
        w = self._command(pos, orn, closed)
        if not (self.waypoints and np.allclose(w, self.waypoints[-1], atol=1e-9)):
            self.waypoint = w
            if self.record:
                self.waypoints.append(w)
                self.waypoint_ends.append(self.t)

    def _end(self) -> None:
        if self.record and self.waypoints:
            self.waypoint_ends[-1] = self.t

    def moving(self) -> list[int]:
        if self._moving is None:
            self._moving = [u for u in self.scene.bodies.values()
                            if p.getDynamicsInfo(u, -1, physicsClientId=self.cid)[0] > 0
                            or p.getNumJoints(u, physicsClientId=self.cid) > 0]
        return self._moving

    # -- motion primitives -------------------------------------------------------------------
    def move(self, pos, orn=None, speed=0.4, ang_speed=2.0, settle=0.003, max_settle=90) -> None:
        """Straight line with smooth timing to an end-effector pose, then wait until it is reached."""
        r = self.robot
        p0, q0 = r.target_pos.copy(), r.target_orn.copy()
        pos = np.asarray(pos, float)
        if self._move_noise is not None:
            pos = pos + self._move_noise[0].normal(0.0, self._move_noise[1], 3)
        orn = q0 if orn is None else np.asarray(orn, float)
        self._begin(pos, orn, r.gripper_closed)
        angle = turn_angle(q0, orn)
        seconds = max(np.linalg.norm(pos - p0) / speed, angle / ang_speed, 0.15)
        n = int(np.ceil(seconds * sim.SIM_HZ))
        s = 0.5 - 0.5 * np.cos(np.pi * np.arange(1, n + 1) / n)
        quats = orientation_path(q0, orn, s)
        for si, qi in zip(s, quats):
            self.step(p0 + si * (pos - p0), qi)
        for _ in range(max_settle):
            if np.linalg.norm(r.ee_pose()[0] - pos) < settle:
                break
            self.step()
        self._end()

    def path(self, points, orns=None, speed=0.25) -> None:
        for i, pt in enumerate(points):
            self.move(pt, None if orns is None else orns[i], speed=speed, max_settle=0)

    def gripper(self, closed: bool, steps: int = 60) -> None:
        self._begin(self.robot.target_pos, self.robot.target_orn, closed)
        self.robot.set_gripper(closed)
        self.hold(steps)

    def hold(self, steps: int = 30) -> None:
        for _ in range(steps):
            self.step()
        self._end()

    def execute(self, action) -> None:
        """Drive to a waypoint [x, y, z, rx, ry, rz, gripper] (world frame, axis-angle, 1 = closed):
        a straight move at the executor's speed, then the gripper change, as the expert's segments."""
        a = np.asarray(action, float)
        fast = not self.robot.gripper_closed
        self.move(a[:3], Rotation.from_rotvec(a[3:6]).as_quat(),
                  speed=EXEC_SPEED_OPEN if fast else EXEC_SPEED_CLOSED,
                  ang_speed=EXEC_ANG_SPEED_OPEN if fast else EXEC_ANG_SPEED_CLOSED)
        closed = bool(a[6] > 0.5)
        if closed != self.robot.gripper_closed:
            self.gripper(closed)

    def settle_world(self, steps: int = 60) -> None:
        """Let objects come to rest before the episode starts (not recorded)."""
        self.record, was = False, self.record
        self.hold(steps)
        self.t, self.record = 0, was
        self.waypoint = self._command()


def body_states(cid, uids) -> dict:
    out = {}
    for uid in uids:
        pos, orn = p.getBasePositionAndOrientation(uid, physicsClientId=cid)
        n = p.getNumJoints(uid, physicsClientId=cid)
        q = [s[0] for s in p.getJointStates(uid, range(n), physicsClientId=cid)] if n else []
        out[uid] = (pos, orn, q)
    return out


def restore(cid, states: dict) -> None:
    """Put every body where a snapshot saw it (for rendering only: velocities are not restored)."""
    for uid, (pos, orn, q) in states.items():
        p.resetBasePositionAndOrientation(uid, pos, orn, physicsClientId=cid)
        for j, qj in enumerate(q):
            p.resetJointState(uid, j, qj, physicsClientId=cid)
