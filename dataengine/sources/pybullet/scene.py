"""The tabletop world: named bodies built from primitives, so ray casts hit exactly what is drawn.

Table, floor and walls are boxes (not meshes): their collision shapes equal their visual shapes,
which is what makes ray-cast normals and depth exact. Every body gets a name; segmentation ids are
assigned in registration order (0 = background), either per body or per link for articulated objects.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from . import assets
from .randomization import Appearance

TABLE_TOP_Z = 0.0
TABLE_HALF = (0.6, 0.75, 0.375)           # x, y, z half extents; the top face is at z = 0
TABLE_CENTRE = (0.0, 0.0, -0.375)
ROOM_HALF = 2.2                            # walls this far from the table centre
WALL_HEIGHT = 2.5
FLOOR_Z = -0.75


class Scene:
    """Bodies of one episode and their segmentation names."""

    def __init__(self, cid: int):
        self.cid = cid
        self.bodies: dict[str, int] = {}
        self._ids: dict[tuple[int, int], int] = {}   # (uid, link or -2 = whole body) -> instance id
        self.labels: dict[int, str] = {0: "background"}
        self._lut: np.ndarray | None = None          # [uid, link + 1] -> instance id

    # -- registration ------------------------------------------------------------------------
    def register(self, uid: int, name: str, per_link: bool = False) -> int:
        self.bodies[name] = uid
        links = range(-1, p.getNumJoints(uid, physicsClientId=self.cid)) if per_link else [-2]
        for link in links:
            iid = len(self.labels)
            lname = name if link < 0 else \
                f"{name}/{p.getJointInfo(uid, link, physicsClientId=self.cid)[12].decode()}"
            self._ids[(uid, link)] = iid
            self.labels[iid] = lname
        self._lut = None
        return uid

    def instance_ids(self, raw: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """PyBullet's (uid + (link+1) << 24) mask -> our int32 instance ids (0 = background/unknown)."""
        lut = self.lookup()
        n_uid, n_link = lut.shape
        # One gather: key = uid * n_link + link + 1 indexes the table plus a trailing 0 entry, to
        # which raw = -1 (nothing hit) and unknown uids clip (link + 1 < n_link for every body).
        wide = np.int64 if n_uid * n_link > 2 ** 24 or n_link > 127 else np.int32
        key = (raw & 0xFFFFFF).astype(wide, copy=False) * n_link + (raw >> 24)
        out = np.empty(raw.shape, np.int32) if out is None else out
        np.take(self._lut_flat, key, out=out, mode="clip")
        return out

    def lookup(self) -> np.ndarray:
        """The [uid, link + 1] -> instance id table behind instance_ids (built once per scene)."""
        if self._lut is None:
            uids = [u for u, _ in self._ids] or [0]
            # columns: link + 1 for every link a body can have (whole bodies fill every column)
            links = max([p.getNumJoints(u, physicsClientId=self.cid) for u, _ in self._ids] + [63])
            lut = np.zeros((max(uids) + 1, links + 1), np.int32)
            self._lut_flat = np.zeros(lut.size + 1, np.int32)
            for (uid, link), iid in sorted(self._ids.items(), key=lambda kv: kv[0][1]):
                if link == -2:
                    lut[uid, :] = iid            # whole body: every link
                else:
                    lut[uid, link + 1] = iid
            self._lut_flat[:-1] = lut.reshape(-1)
            self._lut = lut
        return self._lut

    # -- primitives --------------------------------------------------------------------------
    def box(self, name, half, pos, rgba, mass=0.0, orn=(0, 0, 0, 1), friction=0.8) -> int:
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=self.cid)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba,
                                  physicsClientId=self.cid)
        return self._body(name, col, vis, pos, orn, mass, friction)

    def cylinder(self, name, radius, height, pos, rgba, mass=0.0, orn=(0, 0, 0, 1),
                 friction=0.8) -> int:
        col = p.createCollisionShape(p.GEOM_CYLINDER, radius=radius, height=height,
                                     physicsClientId=self.cid)
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=radius, length=height, rgbaColor=rgba,
                                  physicsClientId=self.cid)
        return self._body(name, col, vis, pos, orn, mass, friction)

    def sphere(self, name, radius, pos, rgba, mass=0.0, friction=0.8) -> int:
        col = p.createCollisionShape(p.GEOM_SPHERE, radius=radius, physicsClientId=self.cid)
        vis = p.createVisualShape(p.GEOM_SPHERE, radius=radius, rgbaColor=rgba,
                                  physicsClientId=self.cid)
        return self._body(name, col, vis, pos, (0, 0, 0, 1), mass, friction)

    def compound(self, name, parts, pos, rgba, mass=0.0, orn=(0, 0, 0, 1), friction=0.8) -> int:
        """A rigid body of several boxes: parts = [(half_extents, offset), ...] in the body frame."""
        halves = [list(h) for h, _ in parts]
        offsets = [list(o) for _, o in parts]
        col = p.createCollisionShapeArray([p.GEOM_BOX] * len(parts), halfExtents=halves,
                                          collisionFramePositions=offsets, physicsClientId=self.cid)
        vis = p.createVisualShapeArray([p.GEOM_BOX] * len(parts), halfExtents=halves,
                                       visualFramePositions=offsets,
                                       rgbaColors=[list(rgba)] * len(parts),
                                       physicsClientId=self.cid)
        return self._body(name, col, vis, pos, orn, mass, friction)

    def urdf(self, name, path, pos, orn=(0, 0, 0, 1), fixed=True, per_link=True,
             joint_friction=3.0) -> int:
        uid = p.loadURDF(path, pos, orn, useFixedBase=fixed, physicsClientId=self.cid)
        # PyBullet motorises every joint of a loaded URDF by default with a strong brake; keep a weak
        # one as joint friction, so doors stay shut when bumped but open when pulled by a handle.
        for j in range(p.getNumJoints(uid, physicsClientId=self.cid)):
            p.setJointMotorControl2(uid, j, p.VELOCITY_CONTROL, targetVelocity=0, force=joint_friction,
                                    physicsClientId=self.cid)
        return self.register(uid, name, per_link=per_link)

    def _body(self, name, col, vis, pos, orn, mass, friction) -> int:
        uid = p.createMultiBody(mass, col, vis, basePosition=pos, baseOrientation=orn,
                                physicsClientId=self.cid)
        p.changeDynamics(uid, -1, lateralFriction=friction, physicsClientId=self.cid)
        return self.register(uid, name)

    def texture(self, uid: int, index: int | None, link: int = -1) -> None:
        if index is None:
            return
        tex = p.loadTexture(assets.texture_path(index), physicsClientId=self.cid)
        p.changeVisualShape(uid, link, textureUniqueId=tex, physicsClientId=self.cid)

    def pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        pos, orn = p.getBasePositionAndOrientation(self.bodies[name], physicsClientId=self.cid)
        return np.array(pos), np.array(orn)


def build_environment(scene: Scene, look: Appearance) -> None:
    """Floor, table and four walls (the background), coloured and textured as sampled."""
    table = scene.box("table", TABLE_HALF, TABLE_CENTRE, look.table_rgba)
    scene.texture(table, look.table_texture)
    floor = scene.box("floor", (ROOM_HALF, ROOM_HALF, 0.01), (0, 0, FLOOR_Z - 0.01), look.floor_rgba)
    scene.texture(floor, look.floor_texture)
    zc = FLOOR_Z + WALL_HEIGHT / 2
    for i, (x, y, hx, hy) in enumerate([(ROOM_HALF, 0, 0.02, ROOM_HALF), (-ROOM_HALF, 0, 0.02, ROOM_HALF),
                                        (0, ROOM_HALF, ROOM_HALF, 0.02), (0, -ROOM_HALF, ROOM_HALF, 0.02)]):
        wall = scene.box(f"wall_{i}", (hx, hy, WALL_HEIGHT / 2), (x, y, zc), look.wall_rgba)
        scene.texture(wall, look.wall_texture)
