"""The 7-DoF action as a network target and back: position normalised by the training actions'
mean and spread, orientation as the hand's approach axis and its finger line, gripper as a logit.
Networks output 14 numbers: 3 position, 3 approach axis, 6 finger line, 1 gripper logit, 1 side logit.

Why not a plain rotation (the 6-D representation, two columns of the matrix): a parallel gripper
turned half a turn about its approach axis z (R and R @ diag(-1, -1, 1), its "twin") looks the same
in a point cloud and grasps the same way, so what the inverse dynamics model can read off the
future state is z and the line of the fingers' x axis, not x's sign. A network that must output x
itself has to cut that circle of lines somewhere (no continuous map turns a line into a direction),
and near the cut it blurs the two signs into a grasp across the handle: put knife's failures lay
within 18 degrees of the experts' own cut (their yaw is in [-90, 90) for joint 7's range) and, with
the twins' smaller loss, of a cut the network chose itself (docs/policy.md). So the rotation is
regressed as z and the finger line x x^T (both the same for the twins: continuous in what the
points show), and x's sign is a classification, `side`: whether x points along SIDE_HINT (projected
off z). A classifier may cut sharply; where its call is wrong for a top-down hand the twin is still
a valid grasp, and decoding turns a top-down hand whose yaw lies beyond 90 + YAW_SLACK degrees back
into the experts' range (so the hint's own cut, at yaw 45 / -135, never lands a hand outside it).
SIDE_HINT is chosen so that no expert hand of ours sits near its cut: top-down hands at yaw +-90 or
0 (close box, drawer, sweep +90; open jar's twist -90) are 45 degrees from it, water plants' side
grasps (z along +x, x turning through 110 degrees as it pours) at least 13 (the 270 demos).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial.transform import Rotation

OUT_DIM = 14
AXIS, LINE, GRIP, SIDE = slice(3, 6), slice(6, 12), 12, 13   # where each part of the output sits
ROT = slice(3, 12)        # the rotation's 9 numbers (axis, then line)
ROT_DIM = 9
REPRESENTATION = "axis_line"   # codec entry of runs with this output layout
MIN_SPREAD = 0.05        # metres: an axis the demonstrations barely move along is not blown up
TOP_DOWN_COS = 0.5       # a hand whose approach axis is within 60 degrees of straight down is "top-down"
YAW_SLACK = np.radians(15)     # decoding leaves a top-down hand's yaw alone up to 90 + 15 degrees either way
SIDE_HINT = np.array([0.5, -0.5, -np.sqrt(0.5)])   # unit: down and towards (+x, -y)
_UPPER = ([0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2])  # x x^T's six distinct entries
_OFF = np.array([1, 1, 1, np.sqrt(2), np.sqrt(2), np.sqrt(2)])   # so their squared error is the Frobenius one


@dataclass
class ActionCodec:
    mean: list[float]
    spread: list[float]
    rotation: str = REPRESENTATION

    @classmethod
    def fit(cls, actions: np.ndarray) -> ActionCodec:
        pos = np.asarray(actions, np.float64)[:, :3]
        return cls(pos.mean(0).tolist(), np.maximum(pos.std(0), MIN_SPREAD).tolist())

    def to_dict(self) -> dict:
        return asdict(self)

    def encode(self, actions: np.ndarray) -> torch.Tensor:
        """[B, 7] actions -> [B, 14] targets."""
        a = np.asarray(actions, np.float64)
        pos = (a[:, :3] - np.asarray(self.mean)) / np.asarray(self.spread)
        R = Rotation.from_rotvec(a[:, 3:6]).as_matrix()
        x, z = R[:, :, 0], R[:, :, 2]
        line = np.einsum("bi,bj->bij", x, x)[:, _UPPER[0], _UPPER[1]] * _OFF
        side = (x * side_hint(z)).sum(1, keepdims=True) > 0
        grip = a[:, 6:7] > 0.5
        return torch.from_numpy(np.concatenate([pos, z, line, grip, side], axis=1).astype(np.float32))

    def decode(self, out: torch.Tensor) -> np.ndarray:
        """[B, 14] network outputs -> [B, 7] actions: z normalised, x the finger line's main direction
        made orthogonal to z and signed by the side logit, y = z cross x."""
        o = out.detach().double().cpu().numpy()
        pos = o[:, :3] * np.asarray(self.spread) + np.asarray(self.mean)
        R = hand_rotation(o[:, AXIS], o[:, LINE], o[:, SIDE] > 0)
        rotvec = Rotation.from_matrix(into_yaw_range(R)).as_rotvec()
        grip = (o[:, GRIP:GRIP + 1] > 0).astype(np.float64)
        return np.concatenate([pos, rotvec, grip], axis=1).astype(np.float32)

    def average(self, out: torch.Tensor) -> torch.Tensor:
        """[K, 14] outputs (one state, K point draws) -> [1, 14]: every part is the same for a hand's
        twins, so a plain mean."""
        return out.mean(dim=0, keepdim=True)


def side_hint(z: np.ndarray) -> np.ndarray:
    """[B, 3] approach axes -> [B, 3] SIDE_HINT made orthogonal to each (the direction x is signed by)."""
    u = SIDE_HINT[None] - (z @ SIDE_HINT)[:, None] * z
    return u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-9)


def hand_rotation(axis: np.ndarray, line: np.ndarray, side: np.ndarray) -> np.ndarray:
    """[B, 3] approach axes, [B, 6] finger lines (x x^T's distinct entries), [B] bool -> [B, 3, 3]."""
    z = axis / np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-9)
    M = np.zeros((len(z), 3, 3))
    M[:, _UPPER[0], _UPPER[1]] = line / _OFF
    M[:, _UPPER[1], _UPPER[0]] = line / _OFF
    x = np.linalg.eigh(M)[1][:, :, -1]                       # the line's direction (the largest eigenvalue)
    x = x - (x * z).sum(1, keepdims=True) * z
    x = x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-9)
    x = np.where(((x * side_hint(z)).sum(1) > 0) == side, 1.0, -1.0)[:, None] * x
    return np.stack([x, np.cross(z, x), z], axis=2)


def twin_where(R: np.ndarray, flip: np.ndarray) -> np.ndarray:
    """[B, 3, 3] hand rotations, [B] bool -> each flagged top-down hand replaced by its half-turn twin."""
    R = np.array(R, np.float64)
    R[flip & (R[:, 2, 2] < -TOP_DOWN_COS), :, :2] *= -1
    return R


def into_yaw_range(R: np.ndarray) -> np.ndarray:
    """[B, 3, 3] hand rotations -> the same with each top-down hand whose yaw (its x axis's heading)
    lies beyond 90 + YAW_SLACK degrees either way replaced by its half-turn twin (the experts' range)."""
    yaw = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    return twin_where(R, np.abs(yaw) > np.pi / 2 + YAW_SLACK)


def action_loss(out: torch.Tensor, target: torch.Tensor) -> tuple[torch.Tensor, dict]:
    """Position and rotation (axis and line) MSE plus the gripper's and the side's binary
    cross-entropy; parts for logging."""
    pos = F.mse_loss(out[:, :3], target[:, :3])
    rot = F.mse_loss(out[:, ROT], target[:, ROT])
    grip = F.binary_cross_entropy_with_logits(out[:, GRIP], target[:, GRIP])
    side = F.binary_cross_entropy_with_logits(out[:, SIDE], target[:, SIDE])
    parts = {"position": pos.item(), "rotation": rot.item(), "gripper": grip.item(), "side": side.item()}
    return pos + rot + grip + side, parts
