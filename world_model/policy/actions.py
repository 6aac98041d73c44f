"""The 7-DoF action as a network target and back: position normalised by the training actions'
mean and spread, orientation as the 6-D rotation representation (two columns of the matrix: no
wrap-around at pi, unlike axis-angle, and the top-down grasps sit right at |rotvec| = pi), gripper
as a logit. Networks output 10 numbers: 3 position, 6 rotation, 1 gripper logit.

Half-turn twins (`ActionCodec.half_turn_twins`): a parallel gripper pointing down grasps the same
way turned half a turn about its approach axis (R and R @ diag(-1, -1, 1): the 6-D target's sign
flips). The experts pick one of the two by a cut (put knife: the hand yaw in [-90, 90) degrees,
which keeps joint 7 in range), so a knife heading a degree either side of the cut asks for hand
yaws 178 degrees apart, and a regression averages them into a grasp across the handle (6 of 7
put-knife failures over 30 seeds lay within 18 degrees of that cut: docs/policy.md). With twins on,
the loss of a top-down target is the smaller of the two twins' (the network may learn the smooth
choice) and decoding turns a top-down hand back into the experts' yaw range. Off vertical (water
plants' side grasp) the twin means another arm posture: the expert's own choice is kept there.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial.transform import Rotation

OUT_DIM = 10
MIN_SPREAD = 0.05        # metres: an axis the demonstrations barely move along is not blown up
TOP_DOWN_COS = 0.5       # a hand whose approach axis is within 60 degrees of straight down is "top-down"
YAW_SLACK = np.radians(15)   # decoding leaves a top-down hand's yaw alone up to 90 + 15 degrees either way


@dataclass
class ActionCodec:
    mean: list[float]
    spread: list[float]
    half_turn_twins: bool = False     # False in runs trained before twins existed: decode as they were

    @classmethod
    def fit(cls, actions: np.ndarray, half_turn_twins: bool = True) -> ActionCodec:
        pos = np.asarray(actions, np.float64)[:, :3]
        return cls(pos.mean(0).tolist(), np.maximum(pos.std(0), MIN_SPREAD).tolist(), bool(half_turn_twins))

    def to_dict(self) -> dict:
        return asdict(self)

    def encode(self, actions: np.ndarray) -> torch.Tensor:
        """[B, 7] actions -> [B, 10] targets."""
        a = np.asarray(actions, np.float64)
        pos = (a[:, :3] - np.asarray(self.mean)) / np.asarray(self.spread)
        rot6 = Rotation.from_rotvec(a[:, 3:6]).as_matrix()[:, :, :2].transpose(0, 2, 1).reshape(-1, 6)
        return torch.from_numpy(np.concatenate([pos, rot6, (a[:, 6:7] > 0.5)], axis=1).astype(np.float32))

    def decode(self, out: torch.Tensor) -> np.ndarray:
        """[B, 10] network outputs -> [B, 7] actions (Gram-Schmidt on the rotation columns)."""
        o = out.detach().double().cpu()
        pos = o[:, :3].numpy() * np.asarray(self.spread) + np.asarray(self.mean)
        a1, a2 = o[:, 3:6], o[:, 6:9]
        b1 = F.normalize(a1, dim=1)
        b2 = F.normalize(a2 - (b1 * a2).sum(1, keepdim=True) * b1, dim=1)
        R = torch.stack([b1, b2, torch.cross(b1, b2, dim=1)], dim=2).numpy()
        if self.half_turn_twins:
            R = into_yaw_range(R)
        rotvec = Rotation.from_matrix(R).as_rotvec()
        grip = (o[:, 9:10].numpy() > 0).astype(np.float64)
        return np.concatenate([pos, rotvec, grip], axis=1).astype(np.float32)


    def average(self, out: torch.Tensor) -> torch.Tensor:
        """[K, 10] outputs (one state, K point draws) -> [1, 10], each draw's rotation first turned
        to the twin nearest draw 0's: twins' 6-D vectors have opposite signs and would cancel."""
        if self.half_turn_twins:
            flip = ((out[:, 3:9] * out[:1, 3:9]).sum(1) < 0) & is_top_down(out[:, 3:9])
            out = out.clone()
            out[flip, 3:9] = -out[flip, 3:9]
        return out.mean(dim=0, keepdim=True)


def is_top_down(rot6: torch.Tensor) -> torch.Tensor:
    """[B, 6] rotation targets/outputs (columns x, y) -> [B] bool: the approach axis z = x cross y
    points within 60 degrees of straight down (a twin's z is the same)."""
    z = torch.cross(F.normalize(rot6[:, :3], dim=1), F.normalize(rot6[:, 3:], dim=1), dim=1)
    return z[:, 2] < -TOP_DOWN_COS


def into_yaw_range(R: np.ndarray) -> np.ndarray:
    """[B, 3, 3] hand rotations -> the same with each top-down hand whose yaw (its x axis's heading)
    lies beyond 90 + YAW_SLACK degrees either way replaced by its half-turn twin (the experts' range)."""
    R = np.array(R, np.float64)
    yaw = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    flip = (R[:, 2, 2] < -TOP_DOWN_COS) & (np.abs(yaw) > np.pi / 2 + YAW_SLACK)
    R[flip, :, :2] *= -1
    return R


def action_loss(out: torch.Tensor, target: torch.Tensor, half_turn_twins: bool = False) -> tuple[torch.Tensor, dict]:
    """Position and rotation MSE plus the gripper's binary cross-entropy; parts for logging. With
    `half_turn_twins` a top-down target's rotation error is the smaller of its own and its twin's."""
    pos = F.mse_loss(out[:, :3], target[:, :3])
    err = ((out[:, 3:9] - target[:, 3:9]) ** 2).mean(1)
    if half_turn_twins:
        twin = ((out[:, 3:9] + target[:, 3:9]) ** 2).mean(1)
        err = torch.where(is_top_down(target[:, 3:9]), torch.minimum(err, twin), err)
    rot = err.mean()
    grip = F.binary_cross_entropy_with_logits(out[:, 9], target[:, 9])
    return pos + rot + grip, {"position": pos.item(), "rotation": rot.item(), "gripper": grip.item()}
