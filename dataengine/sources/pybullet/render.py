"""Rendering one camera of a simulated attempt into a CameraClip, in named steps.

`CameraRender(params, world, spec, frames).clip()`:
  1. capture  every frame: restore the snapshot, place the camera, render (TinyRenderer), and record
              the poses of the moving links (for normals and exact flow);
  2. convert  each capture: colour, metric depth, normals + trusted mask, instance ids;
  3. flow     (optional) exact forward/backward flow from the links' motion;
  4. provenance of each modality.
All frames are captured first and converted after, so that a fixed camera's previous frame is
still in the CPU cache when its unchanged pixels are reused (normals.compute `previous`). Ray-cast
normal modes need the live simulator state and convert each frame right after capturing it.
"""

from __future__ import annotations

import cv2
import numpy as np
import pybullet

from ...episode import CameraClip
from . import cameras as cams
from .controller import Snapshot, restore
from .flow import clip_flows
from .normals import link_pose, normals_and_valid
from .world import World

NORMAL_PROVENANCE = {"geometry": "pybullet_analytic_shapes_zbuffer_meshes",
                     "geometry_raycast": "pybullet_analytic_shapes_raycast_meshes",
                     "raycast": "pybullet_raycast", "depth": "depth_to_normals"}


class CameraRender:
    def __init__(self, params, world: World, spec: cams.CameraSpec, frames: list[Snapshot]):
        self.p, self.world, self.spec, self.frames = params, world, spec, frames
        H, W, T = params.height, params.width, len(frames)
        self.rgb = np.empty((T, H, W, 3), np.uint8)
        self.depth = np.empty((T, H, W), np.float32)
        self.want_normals = params.normals != "none"
        self.normal = np.empty((T, H, W, 3), np.float32) if self.want_normals else None
        self.valid = np.empty((T, H, W), bool) if self.want_normals else None
        self.seg = np.empty((T, H, W), np.int32) if params.segmentation else None
        self.raws = np.empty((T, H, W), np.int32) if params.flow else None
        self.poses = np.empty((T, 4, 4))
        self.fixed = spec.T_static is not None
        self.last_raw = None            # the previous converted frame's raw segmentation
        self._links(world)

    def _links(self, world: World) -> None:
        cid, shapes = world.cid, world.shapes
        self.moving = world.run.moving()
        self.static = [u for u in world.scene.bodies.values() if u not in self.moving]
        links = [(u, link) for u in self.moving
                 for link in range(-1, pybullet.getNumJoints(u, physicsClientId=cid))]
        self.rigid_links = links                                   # every moving link: exact flow
        self.moving_primitives = [k for k in links if shapes.get(*k) is not None]   # normals
        self.flow_link_poses: list[dict] = []

    # -- 1. capture ----------------------------------------------------------------------------
    def capture(self, t: int, f: Snapshot):
        p, cid = self.p, self.world.cid
        restore(cid, f.bodies)      # the robot is among the moving bodies
        self.poses[t] = self.spec.T_static if self.fixed else cams.wrist_pose(*f.hand)
        if p.flow:
            self.flow_link_poses.append({k: link_pose(cid, *k) for k in self.rigid_links})
        look = self.world.look
        light = (look.light_direction, look.light_colour)
        return cams.capture(cid, self.poses[t], self.spec.proj, p.width, p.height, light, p.shadows)

    # -- 2. convert ----------------------------------------------------------------------------
    def convert(self, t: int, f: Snapshot, captured, link_poses) -> None:
        H, W = self.p.height, self.p.width
        rgba, zbuf, raw = captured
        cv2.cvtColor(np.asarray(rgba, np.uint8).reshape(H, W, 4), cv2.COLOR_RGBA2RGB, dst=self.rgb[t])
        cams.linearise(zbuf, H, W, out=self.depth[t])
        raw = np.asarray(raw, np.int32).reshape(H, W)
        if self.want_normals:
            self._normals(t, f, raw, link_poses)
        if self.seg is not None:
            self.world.scene.instance_ids(raw, out=self.seg[t])
        if self.raws is not None:
            self.raws[t] = raw
        self.last_raw = raw

    def _normals(self, t: int, f: Snapshot, raw, link_poses) -> None:
        p, cid, K, shapes = self.p, self.world.cid, self.spec.K, self.world.shapes
        if not p.normals.startswith("geometry"):
            self.normal[t], self.valid[t] = normals_and_valid(cid, K, self.poses[t], self.depth[t], raw,
                                                              p.ray_threads, p.normals)
            return
        previous = None
        if self.fixed and t > 0:     # reuse the unmoved bodies' normals of the last frame
            previous = (self.depth[t - 1], self.last_raw, self.normal[t - 1], self.valid[t - 1])
            before = self.frames[t - 1]
            shapes.set_unmoved(self.static + [u for u in self.moving if f.bodies[u] == before.bodies[u]])
        normals_and_valid(cid, K, self.poses[t], self.depth[t], raw, p.ray_threads, p.normals, shapes,
                          previous, out=(self.normal[t], self.valid[t]), link_poses=link_poses)

    # -- the steps in order --------------------------------------------------------------------
    def clip(self) -> CameraClip:
        live = self.p.normals in ("raycast", "geometry_raycast")
        pending = []
        for t, f in enumerate(self.frames):
            captured = self.capture(t, f)
            if live:
                self.convert(t, f, captured, None)
            else:
                poses = {k: link_pose(self.world.cid, *k) for k in self.moving_primitives}
                pending.append((t, f, captured, poses))
        for job in pending:
            self.convert(*job)
        flows = clip_flows(self.depth, self.raws, self.spec.K, self.poses, self.flow_link_poses) \
            if self.p.flow else (None, None, None)
        scene = self.world.scene
        return CameraClip(
            name=self.spec.name, rgb=self.rgb, K=self.spec.K, T_world_cam=self.poses, depth=self.depth,
            depth_kind="metric", normal=self.normal, segmentation=self.seg,
            segmentation_labels=dict(scene.labels) if self.seg is not None else {}, valid=self.valid,
            flow=flows[0], flow_backward=flows[1], flow_valid=flows[2], provenance=self.provenance())

    # -- 4. provenance -------------------------------------------------------------------------
    def provenance(self) -> dict:
        out = {"depth": {"name": "pybullet_zbuffer"}, "rgb": {"name": "pybullet_tinyrenderer"}}
        if self.want_normals:
            out["normal"] = {"name": NORMAL_PROVENANCE.get(self.p.normals)}
        if self.seg is not None:
            out["segmentation"] = {"name": "pybullet_segmentation_mask"}
        if self.p.flow:
            out["flow"] = {"name": "pybullet_rigid_links"}
        return out
