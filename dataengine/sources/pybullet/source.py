"""PyBulletSource: episode `index` runs task `index % len(tasks)` with an expert, then renders it."""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np
import pybullet
from pydantic import Field, field_validator

from ... import geometry
from ...episode import CameraClip, Episode
from ...seeds import derive_seed
from ..base import SourceParams
from . import cameras as cams
from . import sim
from .controller import Runner, restore
from .distractors import add_distractors
from .flow import clip_flows
from .keyframes import discover
from .normals import ShapeCache, link_pose, normals_and_valid
from .randomization import Randomization, sample_appearance
from .robot import STATE_NAMES, Panda
from .scene import Scene, build_environment
from .tasks import DEFAULT_TASKS, TASKS

CameraName = Literal["front", "overhead", "left_shoulder", "right_shoulder", "wrist"]


class PyBulletParams(SourceParams):
    tasks: list[str] = Field(default_factory=lambda: list(DEFAULT_TASKS))
    cameras: list[CameraName] = ["front", "wrist"]
    height: int = Field(128, ge=16, le=1024)
    width: int = Field(128, ge=16, le=1024)
    fov_deg: float = Field(60.0, gt=10, lt=120)          # vertical field of view
    fps: float = Field(10.0, gt=0.5, le=60)              # frames recorded per simulated second
    max_frames: int = Field(60, ge=2, le=1000)           # longer episodes are subsampled evenly
    max_attempts: int = Field(5, ge=1, le=50)
    # "geometry": analytic per primitive, z-buffer differences on the robot's mesh links;
    # "geometry_raycast": the same with ray casts on mesh links (slow); "raycast": every pixel ray
    # cast (slow reference); "depth": geometry.depth_to_normals everywhere; "none": no normals
    normals: Literal["geometry", "geometry_raycast", "raycast", "depth", "none"] = "geometry"
    segmentation: bool = True                            # instance masks (+ labels)
    flow: bool = False          # exact forward/backward flow + visibility from the links' motion
    shadows: bool = False
    ray_threads: int = Field(1, ge=0, le=64)             # rayTestBatch threads (0 = all cores)
    randomization: Randomization = Randomization()

    @field_validator("tasks")
    @classmethod
    def _known_tasks(cls, v):
        unknown = [t for t in v if t not in TASKS]
        if unknown or not v:
            raise ValueError(f"unknown tasks {unknown}; known: {', '.join(TASKS)}" if unknown
                             else "tasks must not be empty")
        return v

    @field_validator("cameras")
    @classmethod
    def _cameras(cls, v):
        if not v or len(set(v)) != len(v):
            raise ValueError("cameras must be non-empty and without repeats")
        return v


class PyBulletSource:
    Params = PyBulletParams

    def __init__(self, params: PyBulletParams, name: str):
        self.params, self.name = params, name

    def task_name(self, index: int) -> str:
        return self.params.tasks[index % len(self.params.tasks)]

    def episode(self, index: int, seed: int) -> Episode:
        task_name = self.task_name(index)
        cid = sim.client()
        for attempt in range(self.params.max_attempts):
            attempt_seed = seed if attempt == 0 else derive_seed(seed, "attempt", attempt)
            world = self._simulate(cid, task_name, attempt_seed)
            if world["success"]:
                return self._render(cid, world, index, seed, attempt_seed, attempt)
        raise RuntimeError(f"pybullet task {task_name!r}: the expert failed {self.params.max_attempts} "
                           f"attempts for seed {seed}")

    def close(self) -> None:
        sim.disconnect()

    # -- simulate ----------------------------------------------------------------------------
    def _simulate(self, cid, task_name, seed, policy=None) -> dict:
        """Build the scene for `seed`, run the expert (or `policy(run, task)`) and judge it."""
        world = self.build_world(cid, task_name, seed)
        run, task = world["run"], world["task"]
        run.settle_world()
        (policy or (lambda r, t: t.expert(r)))(run, task)
        run.hold(int(0.3 * sim.SIM_HZ))     # the world settles; the predicate is judged at rest
        run.snapshots.append(run.snapshot())
        world["success"] = bool(task.success())
        return world

    def build_world(self, cid, task_name, seed) -> dict:
        p = self.params
        rng = np.random.default_rng(seed)
        sim.reset(cid)
        scene = Scene(cid)
        look = sample_appearance(rng, p.randomization)
        build_environment(scene, look)
        robot = Panda(cid, scene)
        task = TASKS[task_name](cid, scene, robot, rng, p.randomization)
        task.build()
        add_distractors(task, rng, p.randomization)
        camera_specs = self._camera_specs(rng)
        steps = max(1, int(round(sim.SIM_HZ / p.fps)))
        run = Runner(cid, scene, robot, steps, on_step=task.on_step)
        instruction = task.instructions[int(rng.integers(len(task.instructions)))]
        return {"scene": scene, "robot": robot, "task": task, "run": run, "look": look,
                "cameras": camera_specs, "instruction": instruction, "task_name": task_name}

    def _camera_specs(self, rng) -> list[cams.CameraSpec]:
        p, r = self.params, self.params.randomization
        K, proj = cams.intrinsics(p.width, p.height, p.fov_deg)
        out = []
        for name in cams.CAMERA_NAMES:      # fixed order: jitter draws do not depend on the selection
            T = None
            if name != "wrist":
                eye, target = cams.FIXED_POSES[name]
                up = (-1.0, 0.0, 0.0) if name == "overhead" else (0.0, 0.0, 1.0)
                T = cams.jitter(geometry.look_at(eye, target, up), rng, r.camera_jitter_m,
                                r.camera_jitter_deg, r.enabled and r.camera_jitter)
            if name in p.cameras:
                out.append(cams.CameraSpec(name, K, proj, T))
        return out

    # -- render ------------------------------------------------------------------------------
    def _render(self, cid, world, index, seed, attempt_seed, attempt) -> Episode:
        p = self.params
        snaps = world["run"].snapshots
        pick = np.unique(np.linspace(0, len(snaps) - 1, min(p.max_frames, len(snaps))).round()
                         .astype(int))
        frames = [snaps[i] for i in pick]
        seconds = (frames[-1].step - frames[0].step) / sim.SIM_HZ
        fps = (len(frames) - 1) / seconds if seconds > 0 else p.fps
        clips = [self._render_camera(cid, world, spec, frames) for spec in world["cameras"]]
        state = np.stack([np.concatenate([f.joints, [float(f.gripper_closed)]]) for f in frames])
        # action[t]: the command in force at the next frame (the last frame repeats its own)
        targets = np.stack([f.target for f in frames])
        action = np.concatenate([targets[1:], targets[-1:]], axis=0)
        task = world["task"]
        keyframes = discover(state[:, -1], np.stack([f.velocities[:7] for f in frames]))
        return Episode(
            episode_id=f"{self.name}-{index:06d}", source=self.name, seed=seed, fps=float(fps),
            instruction=world["instruction"], embodiment="franka_panda", cameras=clips,
            state=state.astype(np.float32), state_names=list(STATE_NAMES),
            action=action.astype(np.float32), ee_pose=np.stack([f.ee for f in frames]),
            keyframes=keyframes, failed_attempts=attempt,
            extra={"task": world["task_name"], "success": True, "attempt_seed": int(attempt_seed),
                   "sim_hz": sim.SIM_HZ, "sim_steps": int(frames[-1].step),
                   "action_convention": "target ee pose (world) and gripper of the next frame",
                   **task.extra()})

    def _render_camera(self, cid, world, spec, frames) -> CameraClip:
        """Render every frame of one camera, then convert: colour, depth, instance ids, normals.

        All frames are rendered first (recording the poses of moving primitive links), then
        converted one after another, so that a fixed camera's previous frame is still in the CPU
        cache when its unchanged pixels are reused (normals.compute `previous`). Ray-cast normal
        modes need the live simulator state and convert each frame right after rendering it."""
        p, look, scene = self.params, world["look"], world["scene"]
        light = (look.light_direction, look.light_colour)
        H, W, T = p.height, p.width, len(frames)
        rgb = np.empty((T, H, W, 3), np.uint8)
        depth = np.empty((T, H, W), np.float32)
        want_normals = p.normals != "none"
        normal = np.empty((T, H, W, 3), np.float32) if want_normals else None
        valid = np.empty((T, H, W), bool) if want_normals else None
        seg = np.empty((T, H, W), np.int32) if p.segmentation else None
        poses = np.empty((T, 4, 4))
        shapes = world.setdefault("shapes", ShapeCache(cid))
        moving = world["run"].moving()
        static = [u for u in scene.bodies.values() if u not in moving]
        moving_links = [(u, link) for u in moving                  # primitive links that move
                        for link in range(-1, pybullet.getNumJoints(u, physicsClientId=cid))
                        if shapes.get(u, link) is not None]
        fixed = spec.T_static is not None
        live = p.normals in ("raycast", "geometry_raycast")
        raws = np.empty((T, H, W), np.int32) if p.flow else None
        rigid_links = [(u, link) for u in moving      # every link that moves, for exact flow
                       for link in range(-1, pybullet.getNumJoints(u, physicsClientId=cid))]
        link_poses_t = []

        def convert(t, f, captured, link_poses):
            rgba, zbuf, raw = captured
            cv2.cvtColor(np.asarray(rgba, np.uint8).reshape(H, W, 4), cv2.COLOR_RGBA2RGB, dst=rgb[t])
            cams.linearise(zbuf, H, W, out=depth[t])
            raw = np.asarray(raw, np.int32).reshape(H, W)
            if want_normals and p.normals.startswith("geometry"):   # fills the clip's arrays
                previous = None
                if fixed and t > 0:     # reuse the unmoved bodies' normals of the last frame
                    previous = (depth[t - 1], last[0], normal[t - 1], valid[t - 1])
                    shapes.set_unmoved(static + [u for u in moving
                                                 if f.bodies[u] == frames[t - 1].bodies[u]])
                normals_and_valid(cid, spec.K, poses[t], depth[t], raw, p.ray_threads,
                                  p.normals, shapes, previous, out=(normal[t], valid[t]),
                                  link_poses=link_poses)
            elif want_normals:
                normal[t], valid[t] = normals_and_valid(cid, spec.K, poses[t], depth[t], raw,
                                                        p.ray_threads, p.normals)
            if seg is not None:
                scene.instance_ids(raw, out=seg[t])
            if raws is not None:
                raws[t] = raw
            last[0] = raw

        last = [None]
        pending = []
        for t, f in enumerate(frames):
            restore(cid, f.bodies)      # the robot is among the moving bodies
            poses[t] = spec.T_static if fixed else cams.wrist_pose(*f.hand)
            if p.flow:
                link_poses_t.append({k: link_pose(cid, *k) for k in rigid_links})
            captured = cams.capture(cid, poses[t], spec.proj, W, H, light, p.shadows)
            if live:
                convert(t, f, captured, None)
            else:
                pending.append((t, f, captured, {k: link_pose(cid, *k) for k in moving_links}))
        for job in pending:
            convert(*job)
        pending.clear()
        normal_name = {"geometry": "pybullet_analytic_shapes_zbuffer_meshes",
                       "geometry_raycast": "pybullet_analytic_shapes_raycast_meshes",
                       "raycast": "pybullet_raycast", "depth": "depth_to_normals"}.get(p.normals)
        provenance = {"depth": {"name": "pybullet_zbuffer"}, "rgb": {"name": "pybullet_tinyrenderer"}}
        if want_normals:
            provenance["normal"] = {"name": normal_name}
        if seg is not None:
            provenance["segmentation"] = {"name": "pybullet_segmentation_mask"}
        flows = (None, None, None)
        if p.flow:
            flows = clip_flows(depth, raws, spec.K, poses, link_poses_t)
            provenance["flow"] = {"name": "pybullet_rigid_links"}
        return CameraClip(
            name=spec.name, rgb=rgb, K=spec.K, T_world_cam=poses, depth=depth, depth_kind="metric",
            normal=normal, segmentation=seg,
            segmentation_labels=dict(scene.labels) if seg is not None else {}, valid=valid,
            flow=flows[0], flow_backward=flows[1], flow_valid=flows[2], provenance=provenance)
