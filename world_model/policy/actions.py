"""The 7-DoF action as a network target and back: position normalised by the training actions'
mean and spread, orientation as the 6-D rotation representation (two columns of the matrix: no
wrap-around at pi, unlike axis-angle, and the top-down grasps sit right at |rotvec| = pi), gripper
as a logit. Networks output 10 numbers: 3 position, 6 rotation, 1 gripper logit.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial.transform import Rotation

OUT_DIM = 10
MIN_SPREAD = 0.05        # metres: an axis the demonstrations barely move along is not blown up


@dataclass
class ActionCodec:
    mean: list[float]
    spread: list[float]

    @classmethod
    def fit(cls, actions: np.ndarray) -> ActionCodec:
        pos = np.asarray(actions, np.float64)[:, :3]
        return cls(pos.mean(0).tolist(), np.maximum(pos.std(0), MIN_SPREAD).tolist())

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
        rotvec = Rotation.from_matrix(R).as_rotvec()
        grip = (o[:, 9:10].numpy() > 0).astype(np.float64)
        return np.concatenate([pos, rotvec, grip], axis=1).astype(np.float32)


def action_loss(out: torch.Tensor, target: torch.Tensor) -> tuple[torch.Tensor, dict]:
    """Position and rotation MSE plus the gripper's binary cross-entropy; parts for logging."""
    pos = F.mse_loss(out[:, :3], target[:, :3])
    rot = F.mse_loss(out[:, 3:9], target[:, 3:9])
    grip = F.binary_cross_entropy_with_logits(out[:, 9], target[:, 9])
    return pos + rot + grip, {"position": pos.item(), "rotation": rot.item(), "gripper": grip.item()}
