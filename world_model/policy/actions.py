"""The 7-DoF action as a network target and back: position normalised by the training actions'
mean and spread, orientation as the 6-D rotation representation (two columns of the matrix: no
wrap-around at pi, unlike axis-angle, and the top-down grasps sit right at |rotvec| = pi), gripper
as a logit. Networks output 11 numbers: 3 position, 6 rotation, 1 gripper logit, 1 twin logit.

Half-turn twins (`ActionCodec.half_turn_twins`): a parallel gripper pointing down grasps the same
way turned half a turn about its approach axis (R and R @ diag(-1, -1, 1): the 6-D vector's sign
flips). The experts pick one of the two by a cut (put knife: the hand yaw in [-90, 90) degrees,
which keeps joint 7 in range), so a knife heading a degree either side of the cut asks for hand
yaws 178 degrees apart, and a regression blurs them into a grasp across the handle
(docs/design/half_turn_twins.md). With twins on,
a top-down target's rotation is regressed up to the twin (the loss is the smaller of the two
twins', so the network may learn the smooth choice), and which twin the expert took is a separate
logit (binary cross-entropy): where that choice is a cut, a wrong call is still a valid grasp; where
it is a habit (open jar twists to -90 degrees, close box turns to +90), the expert's own turn
comes back. Decoding takes the logit's twin, then turns a top-down hand whose yaw lies beyond
90 + YAW_SLACK degrees back into the experts' range. Off vertical (water plants' side grasp) the
twin means another arm posture: the expert's own rotation is regressed as it is.

Each task's yaw range (`yaw_ranges`, fit from the training actions per task): a cut is a rule the
logit learns poorly, and a knife grasped the other way round can only be laid down the other way
round, away from the expert's future keyframes (docs/design/half_turn_twins.md). Where the task is known (`decode(out, task)`, the evaluation
and `LoadedPolicy.for_task`), a top-down hand is given the twin whose yaw lies nearer to that
task's own range in the demonstrations: at a cut (put knife: [-90, 90)) that is the expert's rule
itself, up to the regressed yaw's few degrees; a habit at a cut's edge (open jar's -90, with grasps
in [-45, 45]) keeps its side. Where both twins lie in the range (within `RANGE_TIE` of each other's
distance) the logit decides as before, and an unknown task decodes as before.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial.transform import Rotation

OUT_DIM = 11
ROT, GRIP, TWIN = slice(3, 9), 9, 10     # where the rotation, the gripper logit and the twin logit sit
MIN_SPREAD = 0.05        # metres: an axis the demonstrations barely move along is not blown up
TOP_DOWN_COS = 0.5       # a hand whose approach axis is within 60 degrees of straight down is "top-down"
YAW_SLACK = np.radians(15)   # decoding leaves a top-down hand's yaw alone up to 90 + 15 degrees either way
RANGE_TIE = np.radians(1)    # twins this close in their distance to a task's yaw range: the logit decides


@dataclass
class ActionCodec:
    mean: list[float]
    spread: list[float]
    half_turn_twins: bool = False     # a run's config without the entry decodes without twins
    # task -> [lowest, highest] yaw (radians) of its demonstrations' top-down hands (yaw_ranges_of);
    # a run's config without the entry decodes every task as an unknown one
    yaw_ranges: dict[str, list[float]] | None = None

    @classmethod
    def fit(cls, actions: np.ndarray, half_turn_twins: bool = True, tasks: list[str] | None = None) -> ActionCodec:
        """`tasks`: each action's task, for the per-task yaw ranges (with twins only)."""
        pos = np.asarray(actions, np.float64)[:, :3]
        ranges = yaw_ranges_of(actions, tasks) if half_turn_twins and tasks is not None else None
        return cls(pos.mean(0).tolist(), np.maximum(pos.std(0), MIN_SPREAD).tolist(), bool(half_turn_twins), ranges)

    def to_dict(self) -> dict:
        return asdict(self)

    def encode(self, actions: np.ndarray) -> torch.Tensor:
        """[B, 7] actions -> [B, 11] targets (the twin entry 0: its label depends on the output, action_loss)."""
        a = np.asarray(actions, np.float64)
        pos = (a[:, :3] - np.asarray(self.mean)) / np.asarray(self.spread)
        rot6 = Rotation.from_rotvec(a[:, 3:6]).as_matrix()[:, :, :2].transpose(0, 2, 1).reshape(-1, 6)
        grip = a[:, 6:7] > 0.5
        return torch.from_numpy(np.concatenate([pos, rot6, grip, 0 * grip], axis=1).astype(np.float32))

    def decode(self, out: torch.Tensor, task: str | None = None) -> np.ndarray:
        """[B, 11] network outputs -> [B, 7] actions (Gram-Schmidt on the rotation columns); with the
        `task` known and in `yaw_ranges`, each top-down hand takes the twin nearer its yaw range."""
        o = out.detach().double().cpu()
        pos = o[:, :3].numpy() * np.asarray(self.spread) + np.asarray(self.mean)
        a1, a2 = o[:, 3:6], o[:, 6:9]
        b1 = F.normalize(a1, dim=1)
        b2 = F.normalize(a2 - (b1 * a2).sum(1, keepdim=True) * b1, dim=1)
        R = torch.stack([b1, b2, torch.cross(b1, b2, dim=1)], dim=2).numpy()
        if self.half_turn_twins:
            R = twin_where(R, o[:, TWIN].numpy() > 0)
            known = (self.yaw_ranges or {}).get(task)
            R = into_task_range(R, *known) if known else into_yaw_range(R)
        rotvec = Rotation.from_matrix(R).as_rotvec()
        grip = (o[:, GRIP:GRIP + 1].numpy() > 0).astype(np.float64)
        return np.concatenate([pos, rotvec, grip], axis=1).astype(np.float32)

    def average(self, out: torch.Tensor) -> torch.Tensor:
        """[K, 11] outputs (one state, K point draws) -> [1, 11], each draw first turned to the twin
        nearest draw 0's (twins' 6-D vectors have opposite signs and would cancel; the twin logit,
        relative to its own rotation, changes sign with it)."""
        if self.half_turn_twins:
            flip = ((out[:, ROT] * out[:1, ROT]).sum(1) < 0) & is_top_down(out[:, ROT])
            out = out.clone()
            out[flip, ROT] = -out[flip, ROT]
            out[flip, TWIN] = -out[flip, TWIN]
        return out.mean(dim=0, keepdim=True)


def is_top_down(rot6: torch.Tensor) -> torch.Tensor:
    """[B, 6] rotation targets/outputs (columns x, y) -> [B] bool: the approach axis z = x cross y
    points within 60 degrees of straight down (a twin's z is the same)."""
    z = torch.cross(F.normalize(rot6[:, :3], dim=1), F.normalize(rot6[:, 3:], dim=1), dim=1)
    return z[:, 2] < -TOP_DOWN_COS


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


def hand_yaw(R: np.ndarray) -> np.ndarray:
    """[B, 3, 3] hand rotations -> [B] yaw (radians) of the hand's x axis (robot.top_down's yaw)."""
    return np.arctan2(R[:, 1, 0], R[:, 0, 0])


def yaw_ranges_of(actions: np.ndarray, tasks: list[str]) -> dict[str, list[float]]:
    """task -> [lowest, highest] yaw (radians) of its top-down actions (tasks without one: absent)."""
    a = np.asarray(actions, np.float64)
    if len(tasks) != len(a):
        raise ValueError(f"yaw_ranges_of: {len(a)} actions but {len(tasks)} task names")
    R = Rotation.from_rotvec(a[:, 3:6]).as_matrix()
    down, yaw, names = R[:, 2, 2] < -TOP_DOWN_COS, hand_yaw(R), np.asarray(tasks)
    return {t: [float(yaw[down & (names == t)].min()), float(yaw[down & (names == t)].max())]
            for t in sorted(set(tasks)) if (down & (names == t)).any()}


def into_task_range(R: np.ndarray, lowest: float, highest: float) -> np.ndarray:
    """[B, 3, 3] hand rotations -> each top-down hand turned to its twin where the twin's yaw lies
    nearer (by more than RANGE_TIE) to [lowest, highest] than its own: a task's demonstrated range."""
    yaw = hand_yaw(R)
    own, twin = _outside(yaw, lowest, highest), _outside(yaw + np.pi, lowest, highest)
    return twin_where(R, twin < own - RANGE_TIE)


def _outside(yaw: np.ndarray, lowest: float, highest: float) -> np.ndarray:
    """How far (radians, on the circle) each yaw lies outside [lowest, highest]; 0 inside."""
    centre, half = (lowest + highest) / 2, (highest - lowest) / 2
    off = np.abs((yaw - centre + np.pi) % (2 * np.pi) - np.pi)
    return np.maximum(off - half, 0.0)


def action_loss(out: torch.Tensor, target: torch.Tensor, half_turn_twins: bool = False) -> tuple[torch.Tensor, dict]:
    """Position and rotation MSE plus the gripper's binary cross-entropy; parts for logging. With
    `half_turn_twins` a top-down target's rotation error is the smaller of its own and its twin's,
    and the twin logit learns (cross-entropy) whether the expert's rotation is the output's twin."""
    pos = F.mse_loss(out[:, :3], target[:, :3])
    err = ((out[:, ROT] - target[:, ROT]) ** 2).mean(1)
    twin = torch.zeros(())
    if half_turn_twins:
        top = is_top_down(target[:, ROT])
        err = torch.where(top, torch.minimum(err, ((out[:, ROT] + target[:, ROT]) ** 2).mean(1)), err)
        label = ((out[:, ROT].detach() * target[:, ROT]).sum(1) < 0).float()
        if top.any():
            twin = F.binary_cross_entropy_with_logits(out[top, TWIN], label[top])
    rot = err.mean()
    grip = F.binary_cross_entropy_with_logits(out[:, GRIP], target[:, GRIP])
    parts = {"position": pos.item(), "rotation": rot.item(), "gripper": grip.item(), "twin": twin.item()}
    return pos + rot + grip + twin, parts
