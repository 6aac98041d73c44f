"""A Gymnasium environment per PyBullet task: the dataset's scenes, cameras, actions and success
predicates, step by step (ManiSkill / Meta-World / RLBench-wrapper conventions).

- `reset(seed=s)`: the recipe's randomisation for seed s (the same scene the PyBullet source
  builds for that seed), objects settled;
- `step(action)`: the dataset's 7-DoF action [x, y, z, rx, ry, rz, gripper] (target end-effector
  position in metres, world frame, axis-angle orientation, gripper 1 = closed). With
  `control="keyframe"` (the default) the action is a waypoint, as the dataset stores it: the
  expert's own executor (`Runner.execute`: a straight move with smooth timing until the pose is
  reached, then the gripper change) drives there in one step, so replaying an episode's actions at
  its keyframes reproduces it (benchmarks/keyframe_replay.py). With `control="frame"` the action is
  held as the robot's command for one recorded frame (sim rate / fps physics steps), for policies
  that act at the frame rate. Both go through the expert's low-level controller (Runner.step:
  operational-space IK targets, grasp attachment);
- observations: per chosen camera RGB, metric depth, normals (OpenCV camera frame), K and
  T_world_cam; the robot state (7 joints, 2 fingers, gripper flag), the end effector's measured
  pose `ee_pose` (world <- panda_grasptarget, as the shards store it) and a world-frame point cloud
  of `points` points sampled from all cameras' depth (background beyond `max_range` dropped);
- `perturb=FACTOR` (camera_jitter, lighting, textures, distractors, object_size): every scene has
  that randomisation factor beyond its training range (sources/pybullet/perturb.py), the others as
  the recipe's defaults: Colosseum-style scoring one factor at a time;
- `info["success"]`: the task's predicate after every step; reward 1.0 on success (sparse), the
  episode terminates on success and truncates after `max_steps`;
- actions outside `action_space` are clipped to it (`info["action_clipped"]` says so); NaN, inf or
  a wrong shape is an ActionError (a ValueError).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from scipy.spatial.transform import Rotation

from .. import geometry
from ..sources.pybullet import cameras as cams
from ..sources.pybullet import sim
from ..sources.pybullet.normals import normals_and_valid
from ..sources.pybullet.perturb import FACTORS
from ..sources.pybullet.source import PyBulletSource
from ..sources.pybullet.tasks import TASKS

WORKSPACE_LOW = np.array([-1.0, -1.0, 0.0, -np.pi, -np.pi, -np.pi, 0.0], np.float32)
WORKSPACE_HIGH = np.array([1.0, 1.0, 1.5, np.pi, np.pi, np.pi, 1.0], np.float32)
CONTROLS = ("keyframe", "frame")


class PyBulletTaskEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, task: str, cameras=("front",), height: int = 64, width: int = 64,
                 fps: float = 10.0, max_steps: int = 200, points: int = 1024, max_range: float = 2.5,
                 normals: str = "depth", render_mode: str | None = None, control: str = "keyframe",
                 perturb: str | None = None):
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}; known: {', '.join(TASKS)}")
        if control not in CONTROLS:
            raise ValueError(f"control must be one of {CONTROLS}, got {control!r}")
        if perturb is not None and perturb not in FACTORS:
            raise ValueError(f"unknown perturbation {perturb!r}; known: {', '.join(FACTORS)}")
        self.control, self.perturb = control, perturb
        self.source = PyBulletSource(PyBulletSource.Params(tasks=[task], cameras=list(cameras), height=height,
                                                           width=width, fps=fps, perturb=perturb), name="env")
        self.task_name, self.camera_names = task, tuple(cameras)
        self.H, self.W, self.max_steps, self.n_points, self.max_range = height, width, max_steps, points, max_range
        self.normal_mode, self.render_mode = normals, render_mode
        self.action_space = spaces.Box(WORKSPACE_LOW, WORKSPACE_HIGH, dtype=np.float32)
        self.observation_space = self._observation_space()
        self.world = None
        self._steps = 0

    def _observation_space(self) -> spaces.Dict:
        H, W = self.H, self.W
        cam = spaces.Dict({
            "rgb": spaces.Box(0, 255, (H, W, 3), np.uint8),
            "depth": spaces.Box(0.0, np.inf, (H, W), np.float32),
            "normal": spaces.Box(-1.0, 1.0, (H, W, 3), np.float32),
            "K": spaces.Box(-np.inf, np.inf, (3, 3), np.float32),
            "T_world_cam": spaces.Box(-np.inf, np.inf, (4, 4), np.float32)})
        return spaces.Dict({"cameras": spaces.Dict({c: cam for c in self.camera_names}),
                            "state": spaces.Box(-np.inf, np.inf, (10,), np.float32),
                            "ee_pose": spaces.Box(-np.inf, np.inf, (4, 4), np.float32),
                            "points": spaces.Box(-np.inf, np.inf, (self.n_points, 3), np.float32)})

    # -- Gymnasium API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        scene_seed = int(self.np_random.integers(2**31)) if seed is None else int(seed)
        self.cid = sim.client()
        self.world = self.source.build_world(self.cid, self.task_name, scene_seed)
        self.world.run.settle_world()
        self.world.run.record = False
        self._steps = 0
        return self._observe(), {"success": bool(self.world.task.success()), "scene_seed": scene_seed,
                                 "instruction": self.world.instruction}

    def step(self, action):
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        a, clipped = checked_action(action, self.action_space)
        run, robot = self.world.run, self.world.robot
        if self.control == "keyframe":
            run.execute(a)
        else:
            closed = a[6] > 0.5
            if closed != robot.gripper_closed:
                robot.set_gripper(closed)
            orn = Rotation.from_rotvec(a[3:6]).as_quat()
            for _ in range(run.steps_per_frame):
                run.step(a[:3], orn)
        self._steps += 1
        success = bool(self.world.task.success())
        truncated = self._steps >= self.max_steps and not success
        return self._observe(), float(success), success, truncated, {"success": success,
                                                                     "action_clipped": clipped}

    def render(self):
        if self.render_mode == "rgb_array" and self.world is not None:
            return self._observe()["cameras"][self.camera_names[0]]["rgb"]
        return None

    def close(self) -> None:
        self.world = None

    # -- observations ----------------------------------------------------------------------------
    def _observe(self) -> dict[str, Any]:
        look, robot = self.world.look, self.world.robot
        light = (look.light_direction, look.light_colour)
        views, clouds = {}, []
        for spec in self.world.cameras:
            T = spec.T_static if spec.T_static is not None else cams.wrist_pose(*robot.hand_pose())
            rgb, depth, raw = cams.render(self.cid, T, spec.K, spec.proj, self.W, self.H, light)
            normal, _ = normals_and_valid(self.cid, spec.K, T, depth, raw, mode=self.normal_mode,
                                          cache=self.world.shapes)
            views[spec.name] = {"rgb": rgb, "depth": depth, "normal": normal.astype(np.float32),
                                "K": spec.K.astype(np.float32), "T_world_cam": T.astype(np.float32)}
            near = (depth > 0) & (depth < self.max_range)
            clouds.append(geometry.transform_points(T, geometry.backproject(depth, spec.K)[near]))
        return {"cameras": views, "state": robot.state().astype(np.float32),   # 9 joints + gripper flag
                "ee_pose": _pose_matrix(*robot.ee_pose()), "points": self._sample(np.concatenate(clouds))}

    def _sample(self, pts: np.ndarray) -> np.ndarray:
        if len(pts) == 0:
            return np.zeros((self.n_points, 3), np.float32)
        idx = self.np_random.choice(len(pts), self.n_points, replace=len(pts) < self.n_points)
        return pts[idx].astype(np.float32)


class ActionError(ValueError):
    """An action that is not 7 finite numbers (a ValueError, as Gymnasium environments raise)."""


def checked_action(action, space: spaces.Box) -> tuple[np.ndarray, bool]:
    """(the action clipped to the declared space, whether clipping changed it). NaN, inf, a wrong
    shape or non-numbers are refused (ActionError): there is no nearest valid action to them. A
    finite action outside the space is clipped per component, as gymnasium.wrappers.ClipAction
    does, so a target 1e6 m away is the workspace's edge (a move of a few seconds), never a
    trajectory sized by its distance."""
    try:
        a = np.asarray(action, np.float64)
    except (TypeError, ValueError):
        raise ActionError(f"action must be 7 finite numbers [x, y, z, rx, ry, rz, gripper], "
                          f"got {type(action).__name__}") from None
    if a.shape != (7,) or not np.isfinite(a).all():
        what = (f"shape {list(a.shape)}" if a.shape != (7,)
                else f"non-finite values at indices {np.flatnonzero(~np.isfinite(a)).tolist()}")
        raise ActionError(f"action must be 7 finite numbers [x, y, z, rx, ry, rz, gripper], got {what}")
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    inside = np.clip(a, low, high)
    return inside, bool((inside != a).any())


def _pose_matrix(pos, quat) -> np.ndarray:
    """[4, 4] float32 world <- end effector from a position and an (x, y, z, w) quaternion (the
    shards' `ee_pose` convention: the measured `panda_grasptarget` pose)."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = Rotation.from_quat(quat).as_matrix(), pos
    return T.astype(np.float32)
