"""Two independent sources agree: z-buffer depth vs ray casts, analytic normals vs ray normals,
the depth-to-normal operator vs geometry; K and T_world_cam project known world points."""

import numpy as np
import pytest

pytest.importorskip("pybullet")

from dataengine import geometry  # noqa: E402
from dataengine.sources.pybullet import PyBulletSource, cameras, normals, sim  # noqa: E402
from dataengine.sources.pybullet.controller import restore  # noqa: E402

H, W = 48, 64


@pytest.fixture(scope="module")
def world():
    params = PyBulletSource.Params(cameras=["front", "overhead", "left_shoulder", "wrist"],
                                   height=H, width=W, tasks=["pick_and_place"])
    src = PyBulletSource(params, "geo")
    cid = sim.client()
    w = src._simulate(cid, "pick_and_place", 3)
    snap = w.run.snapshots[len(w.run.snapshots) // 2]
    restore(cid, snap.bodies)
    w.snap = snap      # the test's chosen moment, carried with the world
    return w


def _views(world, snap=None):
    snap = snap or world.snap
    restore(world.cid, snap.bodies)
    for spec in world.cameras:
        T = spec.T_static if spec.T_static is not None else cameras.wrist_pose(*snap.hand)
        rgb, depth, raw = cameras.render(world.cid, T, spec.K, spec.proj, W, H, ((0, 0, 1), (1, 1, 1)))
        yield spec, T, depth, raw


def _angle_deg(a, b):
    return np.degrees(np.arccos(np.clip(np.sum(a * b, -1), -1, 1)))


def test_backprojected_depth_meets_ray_hits(world):
    for spec, T, depth, raw in _views(world):
        z_ray, _, uids = cameras.raycast(world.cid, spec.K, T, H, W)
        hit_ray = geometry.transform_points(T, geometry.backproject(z_ray, spec.K))
        hit_depth = geometry.transform_points(T, geometry.backproject(depth, spec.K))
        primitive = (depth > 0) & (uids >= 0) & ((raw & 0xFFFFFF) != world.robot.uid)
        err = np.linalg.norm(hit_ray - hit_depth, axis=-1)[primitive]
        assert primitive.mean() > 0.5, spec.name
        assert np.median(err) < 1e-3, (spec.name, np.median(err))


def test_principal_point_is_tinyrenderer_convention(world):
    """With (W-1)/2, (H-1)/2 the back-projection misses the ray hits by millimetres."""
    spec, T, depth, raw = next(_views(world))
    assert spec.K[0, 2] == W / 2 and spec.K[1, 2] == H / 2 - 1
    K_centre = spec.K.copy()
    K_centre[0, 2], K_centre[1, 2] = (W - 1) / 2, (H - 1) / 2
    z_ray, _, _ = cameras.raycast(world.cid, K_centre, T, H, W)
    m = (depth > 0) & (z_ray > 0)
    assert np.median(np.abs(z_ray - depth)[m]) > 5 * np.median(
        np.abs(cameras.raycast(world.cid, spec.K, T, H, W)[0] - depth)[m])


def test_normals_match_ray_normals_on_planes_and_boxes(world):
    scene = world.scene
    boxes = {scene.bodies[n] for n in ("table", "cube", "floor", "wall_0", "wall_1", "wall_2", "wall_3")}
    for spec, T, depth, raw in _views(world):
        n_geo, valid = normals.normals_and_valid(world.cid, spec.K, T, depth, raw, mode="geometry")
        _, n_ray_world, uids = cameras.raycast(world.cid, spec.K, T, H, W)
        n_ray = n_ray_world @ T[:3, :3]
        on_box = valid & np.isin(raw & 0xFFFFFF, list(boxes)) & (uids >= 0)
        assert on_box.mean() > 0.3, spec.name
        assert np.median(_angle_deg(n_geo, n_ray)[on_box]) < 2.0, spec.name
        # facing the camera and unit length
        pts = geometry.backproject(depth, spec.K)
        assert np.all(np.sum(n_geo * pts, -1)[valid] <= 1e-9)
        assert np.allclose(np.linalg.norm(n_geo[valid], axis=-1), 1, atol=1e-5)
        # the documented depth operator agrees with geometry on the planar table
        table = valid & ((raw & 0xFFFFFF) == scene.bodies["table"])
        n_dep = geometry.depth_to_normals(depth, spec.K)
        assert np.median(_angle_deg(n_dep, n_geo)[table]) < 2.0, spec.name


def test_projecting_a_known_world_point(world):
    """The top-face centre of the cube (at rest, first frame) projects onto a cube pixel whose
    back-projected point lies on that face."""
    scene = world.scene
    first = world.run.snapshots[0]
    pos = np.array(first.bodies[scene.bodies["cube"]][0])
    top = pos + np.array([0, 0, world.task.half])
    for spec, T, depth, raw in _views(world, first):
        if spec.name == "wrist":
            continue
        p_cam = geometry.transform_points(np.linalg.inv(T), top[None])[0]
        u, v = geometry.project(p_cam[None], spec.K)[0]
        ui, vi = int(round(u)), int(round(v))
        assert 0 <= ui < W and 0 <= vi < H, spec.name
        assert (raw[vi, ui] & 0xFFFFFF) == scene.bodies["cube"], spec.name
        # the pixel's back-projected point lies on the (horizontal) top face, next to the point
        back = geometry.transform_points(T, geometry.backproject(depth, spec.K)[vi, ui][None])[0]
        assert abs(back[2] - top[2]) < 0.003, spec.name
        assert np.linalg.norm(back - top) < 2.0 * p_cam[2] / spec.K[0, 0], spec.name


def test_wrist_camera_follows_the_hand(world):
    snaps = world.run.snapshots
    a, b = cameras.wrist_pose(*snaps[0].hand), cameras.wrist_pose(*snaps[len(snaps) // 2].hand)
    assert np.linalg.norm(a[:3, 3] - b[:3, 3]) > 0.05
    ee = snaps[0].ee[:3, 3]
    in_cam = geometry.transform_points(np.linalg.inv(a), ee[None])[0]
    assert in_cam[2] > 0   # the grasp point is in front of the wrist camera


def test_robot_normals_from_the_zbuffer_follow_its_collision_hulls(world):
    """Mesh links (the Panda) get z-buffer-difference normals; the ray-cast normals of its convex
    collision hulls are a near but not exact reference (the hulls are not the drawn meshes)."""
    robot, errs = world.robot.uid, []
    for spec, T, depth, raw in _views(world):
        n_geo, valid = normals.normals_and_valid(world.cid, spec.K, T, depth, raw, mode="geometry")
        n_ray, ok_ray = normals.normals_and_valid(world.cid, spec.K, T, depth, raw,
                                                  mode="geometry_raycast")
        on_robot = (raw & 0xFFFFFF) == robot
        m = on_robot & valid & ok_ray
        errs.append(_angle_deg(n_geo, n_ray)[m])
        assert valid[on_robot].mean() > 0.8, spec.name
        pts = geometry.backproject(depth, spec.K)
        assert np.all(np.sum(n_geo * pts, -1)[on_robot] <= 1e-6)
    errs = np.concatenate(errs)
    # measured: about 12 deg median at this 64x48 size, 5-7 deg at 128-256 (docs/pybullet.md)
    assert len(errs) > 100 and np.median(errs) < 20.0, np.median(errs)


def test_reused_normals_of_a_fixed_camera_equal_recomputed_ones(world):
    """A fixed camera's unchanged static pixels keep last frame's normals: the same as computing."""
    from dataengine.sources.pybullet import normals
    snaps, cid = world.run.snapshots, world.cid
    spec = world.cameras[0]
    cache = normals.ShapeCache(cid)
    moving = world.run.moving()
    cache.set_unmoved([u for u in world.scene.bodies.values() if u not in moving])
    frames = []
    for snap in (snaps[len(snaps) // 3], snaps[len(snaps) // 3 + 2]):
        restore(cid, snap.bodies)
        _, depth, raw = cameras.render(cid, spec.T_static, spec.K, spec.proj, W, H, ((0, 0, 1), (1, 1, 1)))
        frames.append((depth, raw))
    n0, v0 = normals.compute(cid, spec.K, spec.T_static, *frames[0], cache)
    full = normals.compute(cid, spec.K, spec.T_static, *frames[1], cache)
    reused = normals.compute(cid, spec.K, spec.T_static, *frames[1], cache,
                             previous=(*frames[0], n0, v0))
    np.testing.assert_array_equal(full[1], reused[1])
    np.testing.assert_allclose(full[0], reused[0], atol=1e-6)


def test_instance_ids_map_bodies_and_links(world):
    scene = world.scene
    robot = world.robot.uid
    raw = np.array([[-1, robot, robot + (5 << 24)], [scene.bodies["table"], 999, 0]], np.int32)
    ids = scene.instance_ids(raw)
    assert scene.labels[ids[0, 1]] == scene.labels[ids[0, 2]] == "robot"
    assert scene.labels[ids[1, 0]] == "table" and ids[0, 0] == 0 and ids[1, 1] == 0
