"""PyBulletSource: episode `index` runs task `index % len(tasks)` with an expert, then renders it."""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, field_validator

from ... import geometry
from ...episode import Episode
from ...seeds import derive_seed
from ..base import SourceParams
from . import cameras as cams
from . import sim
from .controller import Runner
from .distractors import add_distractors
from .keyframes import keyframe_positions, snapshots_to_keep, waypoint_snapshots
from .perturb import heldout_textures, perturbed_randomization
from .randomization import Randomization, sample_appearance
from .render import CameraRender
from .robot import STATE_NAMES, Panda
from .scene import Scene, build_environment
from .tasks import DEFAULT_TASKS, TASKS
from .tasks.base import NoFreePlace
from .world import World

ACTION_CONVENTION = ("the expert's current waypoint: target ee pose (world) and gripper where the segment "
                     "in force ends; replayed by Runner.execute (the environment's keyframe control)")
KEYFRAME_CONVENTION = ("0, the first frame after each expert waypoint is reached, the last frame; the action "
                       "at keyframe i is waypoint i+1")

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
    # DART-style noise injection (Laskey et al. 2017): every expert move's target position is offset by
    # Gaussian noise of this standard deviation (metres, per axis) and the offset target is what is
    # executed and recorded as the action, so the data stays consistent and shows states a little off
    # the expert's path (the ones a learned policy's own errors lead to). 0 = the noiseless expert.
    expert_noise_m: float = Field(0.0, ge=0.0, le=0.05)
    # Several executions of the same scenes (cross-execution policy pairs: world_model/policy/training.py):
    # with `scene_seed` set, episode i's scene is seed scene_seed + i instead of the plan's, so two sources
    # with the same value and tasks show the same scenes in the same order; `noise_seed` draws each
    # one's expert noise apart (0: the noise seed as without it).
    scene_seed: int | None = Field(None, ge=0, le=2**31)
    noise_seed: int = Field(0, ge=0)
    # Perturbed scenes (perturb.py): one randomisation factor beyond its training range, e.g. for a
    # held-out set of scenes that differ from the training scenes in that factor alone.
    perturb: Literal["camera_jitter", "lighting", "textures", "distractors", "object_size"] | None = None
    identity_neutral_defaults: ClassVar[tuple[str, ...]] = ("expert_noise_m", "scene_seed", "noise_seed",
                                                            "perturb")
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
        if self.params.scene_seed is not None:
            seed = self.params.scene_seed + index
        cid = sim.client()
        for attempt in range(self.params.max_attempts):
            attempt_seed = seed if attempt == 0 else derive_seed(seed, "attempt", attempt)
            try:
                world = self._simulate(cid, task_name, attempt_seed)
            except NoFreePlace:          # a crowded layout counts as a failed attempt
                continue
            if world.success:
                return self._render(cid, world, index, seed, attempt_seed, attempt)
        raise RuntimeError(f"pybullet task {task_name!r}: the expert failed {self.params.max_attempts} "
                           f"attempts for seed {seed}")

    def close(self) -> None:
        sim.disconnect()

    # -- simulate ----------------------------------------------------------------------------
    def _simulate(self, cid, task_name, seed, policy=None) -> World:
        """Build the scene for `seed`, run the expert (or `policy(run, task)`) and judge it."""
        world = self.build_world(cid, task_name, seed)
        run, task = world.run, world.task
        run.settle_world()
        if policy is None and self.params.expert_noise_m > 0:
            salt = ("expert_noise",) + ((self.params.noise_seed,) if self.params.noise_seed else ())
            run.perturb_moves(np.random.default_rng(derive_seed(seed, *salt)), self.params.expert_noise_m)
        (policy or (lambda r, t: t.expert(r)))(run, task)
        run.hold(int(0.3 * sim.SIM_HZ))     # the world settles; the predicate is judged at rest
        run.snapshots.append(run.snapshot())
        world.success = bool(task.success())
        return world

    def build_world(self, cid, task_name, seed) -> World:
        p = self.params
        rand = perturbed_randomization(p.randomization, p.perturb)
        rng = np.random.default_rng(seed)
        sim.reset(cid)
        scene = Scene(cid)
        look = sample_appearance(rng, rand)
        if p.perturb == "textures":
            look = heldout_textures(look)
        build_environment(scene, look)
        robot = Panda(cid, scene)
        task = TASKS[task_name](cid, scene, robot, rng, rand)
        task.build()
        add_distractors(task, rng, rand)
        camera_specs = self._camera_specs(rng, rand)
        steps = max(1, int(round(sim.SIM_HZ / p.fps)))
        run = Runner(cid, scene, robot, steps, on_step=task.on_step)
        instruction = task.instructions[int(rng.integers(len(task.instructions)))]
        return World(cid=cid, task_name=task_name, scene=scene, robot=robot, task=task, run=run,
                     look=look, cameras=camera_specs, instruction=instruction)

    def _camera_specs(self, rng, r: Randomization) -> list[cams.CameraSpec]:
        p = self.params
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
    def recorded_frames(self, world) -> tuple[list, list[int], np.ndarray]:
        """The frames an episode keeps (snapshots), its keyframe positions and the action per frame:
        the waypoint the segment in force ends at (keyframes.py explains why)."""
        snaps, run = world.run.snapshots, world.run
        keys = waypoint_snapshots([f.step for f in snaps], run.waypoint_ends)
        pick = snapshots_to_keep(len(snaps), keys, self.params.max_frames)
        frames = [snaps[i] for i in pick]
        action = np.stack([f.waypoint for f in frames])
        return frames, keyframe_positions(pick, keys), action

    def _render(self, cid, world, index, seed, attempt_seed, attempt) -> Episode:
        p = self.params
        frames, keyframes, action = self.recorded_frames(world)
        seconds = (frames[-1].step - frames[0].step) / sim.SIM_HZ
        fps = (len(frames) - 1) / seconds if seconds > 0 else p.fps
        clips = [CameraRender(p, world, spec, frames).clip() for spec in world.cameras]
        state = np.stack([np.concatenate([f.joints, [float(f.gripper_closed)]]) for f in frames])
        task = world.task
        return Episode(
            episode_id=f"{self.name}-{index:06d}", source=self.name, seed=seed, fps=float(fps),
            instruction=world.instruction, embodiment="franka_panda", cameras=clips,
            state=state.astype(np.float32), state_names=list(STATE_NAMES),
            action=action.astype(np.float32), ee_pose=np.stack([f.ee for f in frames]),
            keyframes=keyframes, failed_attempts=attempt,
            extra={"task": world.task_name, "success": True, "attempt_seed": int(attempt_seed),
                   "sim_hz": sim.SIM_HZ, "sim_steps": int(frames[-1].step),
                   "action_convention": ACTION_CONVENTION, "keyframe_convention": KEYFRAME_CONVENTION,
                   **task.extra()})
