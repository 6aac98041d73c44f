"""What a policy sees of one moment: the chosen cameras' views, and the point cloud and image made
from them. The same code turns a dataset keyframe and a live environment observation into a state,
so training and closed-loop evaluation see identical inputs.

The point cloud follows the paper's appendix: world-frame points back-projected from metric depth
with K and T_world_cam, the background and the floor removed, the table top and everything above
it (objects, the robot) kept, then N points sampled. The cut is a world-frame box over the table
(dataengine/sources/pybullet/scene.py: the top face at z = 0, 1.2 m x 1.5 m) rather than the
segmentation masks, because the environment's observations carry no masks; on the shards both give
the same cloud up to the table's side faces.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import numpy as np

from dataengine.api import geometry

# world-frame box kept (metres): the table top (z = 0) with a margin, up to above the robot's reach
TABLE_TOP_Z = 0.0
KEEP_LOW = np.array([-0.65, -0.8, -0.01])
KEEP_HIGH = np.array([0.65, 0.8, 1.2])
# coordinates are fed to the networks centred and scaled to about [-1, 1]
CLOUD_CENTRE = np.array([0.0, 0.0, 0.4], np.float32)
CLOUD_SCALE = np.float32(0.6)
# change_feature's range, in the network's units (0.05 = 3 cm): about two pixels' footprint at 64x64
CHANGE_REACH = 0.05
CHANGED_SHARE = 0.25     # of a state's sampled points, drawn from those that changed against the other state


@dataclass
class View:
    rgb: np.ndarray          # [H, W, 3] uint8
    depth: np.ndarray        # [H, W] float32 metric z-depth, 0 = invalid
    K: np.ndarray            # [3, 3]
    T_world_cam: np.ndarray  # [4, 4] world <- camera


@dataclass
class State:
    views: dict[str, View]   # camera name -> view, in the run's camera order
    # the robot's proprioception at this moment (the dataset's / environment's `state`: 7 arm joints,
    # 2 finger joints, gripper_closed last); None where unknown: a predicted (or oracle) future keyframe
    robot: np.ndarray | None = None
    # the end effector's measured pose (world <- end effector, [4, 4]: the dataset's / environment's
    # `ee_pose`); None where unknown (a predicted future keyframe)
    hand: np.ndarray | None = None
    _cloud: np.ndarray | None = None
    _tree: object | None = None
    _changes: dict = field(default_factory=dict)

    def tree(self):
        """A KD-tree of the cloud's coordinates in the network's units (built once)."""
        if self._tree is None:
            from scipy.spatial import cKDTree

            self._tree = cKDTree((self.cloud()[:, :3] - CLOUD_CENTRE) / CLOUD_SCALE)
        return self._tree

    def change_against(self, other: State) -> np.ndarray:
        """[M] change_feature of every point of this cloud against `other` (computed once per other
        state; the cache holds `other` itself, so an id is never reused for another state)."""
        hit = self._changes.get(id(other))
        if hit is None or hit[0] is not other:
            hit = (other, change_feature(_network_units(self.cloud()), other))
            self._changes[id(other)] = hit
        return hit[1]

    def cloud(self) -> np.ndarray:
        """[M, 6] float32: every kept world point (x, y, z) and its colour in [0, 1] (computed once:
        training samples a state's cloud at every step)."""
        if self._cloud is None:
            self._cloud = self._make_cloud()
        return self._cloud

    def _make_cloud(self) -> np.ndarray:
        parts = []
        for v in self.views.values():
            valid = v.depth > 0
            pts = geometry.transform_points(np.asarray(v.T_world_cam, np.float64),
                                            geometry.backproject(v.depth, np.asarray(v.K, np.float64))[valid])
            keep = np.all((pts >= KEEP_LOW) & (pts <= KEEP_HIGH), axis=1)
            parts.append(np.concatenate([pts[keep], v.rgb[valid][keep] / 255.0], axis=1))
        return np.concatenate(parts).astype(np.float32)

    def image(self, camera: str) -> np.ndarray:
        """[3, H, W] float32 in [0, 1] of one camera."""
        return np.ascontiguousarray(self.views[camera].rgb.transpose(2, 0, 1), np.float32) / 255.0


def cache_changes(pairs: list[tuple[State, State]], progress: bool = False) -> None:
    """Compute every change_feature the pairs will ask for (each state against its partner, both
    ways), one KD-tree at a time, and drop each tree once its partners are done: training then holds
    the features but not the trees (most of a pointnet_id training's memory; its peak: docs/results/policy.md).
    The features are the ones computed lazily otherwise, so training is byte for byte the same; a
    state met later (acting) builds its tree again when asked."""
    partners: dict[int, tuple[State, list[State]]] = {}
    for a, b in pairs:
        for tree_of, queried in ((b, a), (a, b)):
            partners.setdefault(id(tree_of), (tree_of, []))[1].append(queried)
    start = time.perf_counter()
    for i, (tree_of, queried) in enumerate(partners.values(), 1):
        for state in queried:
            state.change_against(tree_of)
        tree_of._tree = None
        if progress and (i % 500 == 0 or i == len(partners)):
            rate = i / max(time.perf_counter() - start, 1e-9)
            print(f"\rchange features: {i}/{len(partners)} states  {rate:.0f} states/s  ETA "
                  f"{(len(partners) - i) / rate:.0f} s", end="\n" if i == len(partners) else "",
                  file=sys.stderr, flush=True)


def gripper_closed_now(states: list[State]) -> np.ndarray:
    """[B, 1] float32: 1 where the robot's gripper is closed in each state (its proprioception's last
    entry); InputError for a state without proprioception (a model that reads it needs it)."""
    from dataengine.api import InputError

    out = []
    for i, s in enumerate(states):
        if s.robot is None or len(s.robot) == 0:
            raise InputError(f"state {i} of the batch has no robot state (proprioception): the dataset "
                             "or observation must carry `state`, or train the model without it (--no-proprio)")
        out.append(float(s.robot[-1] > 0.5))
    return np.asarray(out, np.float32)[:, None]


def hand_now(states: list[State]) -> np.ndarray:
    """[B, 9] float32: each state's hand pose, its position in the network's cloud units and the
    first two columns of its rotation (the 6-D representation actions.py regresses); InputError for
    a state without it (a model that reads it needs the dataset's or observation's `ee_pose`)."""
    from dataengine.api import InputError

    out = []
    for i, s in enumerate(states):
        if s.hand is None:
            raise InputError(f"state {i} of the batch has no hand pose (`ee_pose`): the dataset or observation "
                             "must carry it, or train the model without --anchor")
        T = np.asarray(s.hand, np.float32)
        out.append(np.concatenate([(T[:3, 3] - CLOUD_CENTRE) / CLOUD_SCALE, T[:3, 0], T[:3, 1]]))
    return np.asarray(out, np.float32)


def state_from_observation(obs: dict, cameras: list[str]) -> State:
    """A state from a `dataengine/<task>-v0` observation (its per-camera views and robot state)."""
    missing = [c for c in cameras if c not in obs["cameras"]]
    if missing:
        raise ValueError(f"the environment observes {sorted(obs['cameras'])}, the policy needs {missing}")
    return State({c: View(obs["cameras"][c]["rgb"], obs["cameras"][c]["depth"], obs["cameras"][c]["K"],
                          obs["cameras"][c]["T_world_cam"]) for c in cameras},
                 robot=np.asarray(obs["state"], np.float32) if "state" in obs else None,
                 hand=np.asarray(obs["ee_pose"], np.float32) if "ee_pose" in obs else None)


def sample_cloud(cloud: np.ndarray, n: int, rng: np.random.Generator, above: float = 0.5) -> np.ndarray:
    """[n, 6] points drawn from a cloud, coordinates centred and scaled for the network.

    Stratified: a fraction `above` of the points from above the table top (objects and the robot),
    the rest from the table itself. Drawn uniformly, about 90 % of the points land on the table top,
    leaving a 1-2k point CPU model a few dozen points on the gripper and the objects, which are what
    changes between two keyframes. Repeats only where a part has fewer points than asked; an empty
    cloud gives zeros (nothing of the scene in view)."""
    if len(cloud) == 0:
        return np.zeros((n, 6), np.float32)
    return _network_units(cloud[_strata(cloud, n, rng, above)])


def sample_with_change(state: State, other: State, n: int, rng: np.random.Generator,
                       share: float = CHANGED_SHARE, above: float = 0.5) -> np.ndarray:
    """[n, 7]: sample_cloud's points and each point's change_feature against `other`, a `share` of
    the points drawn from those that changed (the gripper and what it moves get dense coverage,
    where the pose is read; the rest as sample_cloud draws them)."""
    cloud = state.cloud()
    if len(cloud) == 0:
        return np.zeros((n, 7), np.float32)
    change = state.change_against(other)
    moved = np.flatnonzero(change >= 0.5)
    n_moved = int(round(n * share)) if len(moved) else 0
    idx = np.concatenate([_draw(moved, n_moved, rng), _strata(cloud, n - n_moved, rng, above)])
    return np.concatenate([_network_units(cloud[idx]), change[idx, None]], axis=1).astype(np.float32)


def change_feature(points: np.ndarray, other: State, reach: float = CHANGE_REACH) -> np.ndarray:
    """[n] how far each point (network units) lies from the other state's cloud, in units of
    `reach` and clipped at 1: 0 where the scene is unchanged, 1 where something moved in or out
    (the gripper, an opened door) by `reach` or more. An empty other cloud counts as all changed."""
    if len(other.cloud()) == 0:
        return np.ones(len(points), np.float32)
    dist, _ = other.tree().query(points[:, :3], k=1)
    return np.minimum(dist / reach, 1.0).astype(np.float32)


def _strata(cloud: np.ndarray, n: int, rng: np.random.Generator, above: float) -> np.ndarray:
    high = np.flatnonzero(cloud[:, 2] > TABLE_TOP_Z + 0.01)
    low = np.flatnonzero(cloud[:, 2] <= TABLE_TOP_Z + 0.01)
    n_high = n if len(low) == 0 else 0 if len(high) == 0 else int(round(n * above))
    return np.concatenate([_draw(high, n_high, rng), _draw(low, n - n_high, rng)])


def _network_units(points: np.ndarray) -> np.ndarray:
    out = points.copy()
    out[:, :3] = (out[:, :3] - CLOUD_CENTRE) / CLOUD_SCALE
    return out


def _draw(pool: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    return pool[rng.choice(len(pool), k, replace=len(pool) < k)] if k else pool[:0]


def relative_noise(x: np.ndarray, rel: float, rng: np.random.Generator) -> np.ndarray:
    """The paper's augmentation: Gaussian noise with a standard deviation of `rel` times the
    data's own spread (per channel over the sample), e.g. rel = 0.2 for its 20 %."""
    if rel <= 0:
        return x
    axes = tuple(range(x.ndim - 1)) if x.ndim == 2 else (1, 2)       # points [n, c] or image [c, h, w]
    spread = x.std(axis=axes, keepdims=True)
    return (x + rng.normal(0.0, 1.0, x.shape).astype(np.float32) * rel * spread).astype(np.float32)
