"""Executing one keyframe action through the Gymnasium environment's `step`.

A keyframe action is a 7-DoF target (end-effector position, axis-angle orientation, gripper) that
may lie far from where the arm is. RLBench hands such a target to a motion planner; here the
executor does what the scripted expert's `Runner.move` does, but only through `env.step`: a
straight line with cosine timing from the current command to the target at the expert's speeds
(0.4 m/s, 2 rad/s), one env step per recorded frame, a short hold until the arm arrives, then the
gripper change, held while the fingers move (the gripper only changes at the end of the motion,
as the expert grasps and releases at rest).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


@dataclass
class ExecutorConfig:
    speed: float = 0.4            # m/s, the expert's default move speed
    ang_speed: float = 2.0        # rad/s
    arrive_frames: int = 3        # frames held at the target after the motion (the arm catches up)
    gripper_frames: int = 3       # frames held after a gripper change (the fingers close or open)


@dataclass
class Executed:
    obs: dict
    success: bool                 # info["success"] seen on any step of this action
    steps: int
    frames: list = field(default_factory=list)   # the first camera's RGB per step, when asked


class KeyframeExecutor:
    """Follows keyframe actions in one episode of a `dataengine/<task>-v0` environment."""

    def __init__(self, env, cfg: ExecutorConfig | None = None, keep_frames: bool = False):
        self.env, self.cfg, self.keep_frames = env, cfg or ExecutorConfig(), keep_frames
        robot = env.unwrapped.world.robot          # the command in force after reset
        self.pos = np.asarray(robot.target_pos, float).copy()
        self.rot = Rotation.from_quat(robot.target_orn)
        self.gripper = float(robot.gripper_closed)
        self.fps = float(env.unwrapped.source.params.fps)

    def execute(self, action) -> Executed:
        a = np.asarray(action, np.float64)
        if a.shape != (7,) or not np.isfinite(a).all():
            raise ValueError(f"a keyframe action is 7 finite numbers [x, y, z, rx, ry, rz, gripper], got {a}")
        pos, rot, grip = a[:3], Rotation.from_rotvec(a[3:6]), float(a[6] > 0.5)
        out = Executed(obs={}, success=False, steps=0)
        for s in self._timing(pos, rot):
            orn = Slerp([0, 1], Rotation.concatenate([self.rot, rot]))(s)
            self._step(np.concatenate([self.pos + s * (pos - self.pos), orn.as_rotvec(), [self.gripper]]), out)
        target = np.concatenate([pos, rot.as_rotvec()])
        for _ in range(self.cfg.arrive_frames):
            self._step(np.concatenate([target, [self.gripper]]), out)
        if grip != self.gripper:
            for _ in range(self.cfg.gripper_frames):
                self._step(np.concatenate([target, [grip]]), out)
        self.pos, self.rot, self.gripper = pos.copy(), rot, grip
        return out

    def _timing(self, pos, rot) -> np.ndarray:
        """Cosine-eased fractions of the way, one per frame (the expert's `move` profile)."""
        angle = (self.rot.inv() * rot).magnitude()
        seconds = max(np.linalg.norm(pos - self.pos) / self.cfg.speed, angle / self.cfg.ang_speed, 0.1)
        n = max(1, int(np.ceil(seconds * self.fps)))
        return 0.5 - 0.5 * np.cos(np.pi * np.arange(1, n + 1) / n)

    def _step(self, action: np.ndarray, out: Executed) -> None:
        obs, _, terminated, truncated, info = self.env.step(action.astype(np.float32))
        out.obs, out.steps = obs, out.steps + 1
        out.success = out.success or bool(info["success"])
        if self.keep_frames:
            out.frames.append(next(iter(obs["cameras"].values()))["rgb"])
