"""The paper's policy: inverse dynamics on point clouds, a_i = ID(s_i, s_{i+1}, instruction).

Each state's point cloud (world frame, background and floor removed: states.py; N points with
colour) goes through one shared PointNet (a per-point MLP, then max- and mean-pooling over the
points: Qi et al. 2017); the two global features, their difference and the instruction embedding
are joined and a 4-layer MLP gives the 7-DoF action (actions.py's 11 outputs). Training adds the
paper's relative Gaussian noise to the point coordinates (not the colours).

Two additions to the paper's model, both switchable for ablations:
- `change`: each point also carries its distance to the other state's cloud (states.py), so the
  points that move between s_i and s_{i+1} (the gripper, a lid, a door) stand out to a per-point MLP
  that otherwise sees one point at a time.
- `head="vote"`: the end-effector position and orientation are voted by the future state's points
  (each point predicts an offset from itself to the target and a weight: the idea of Qi et al.
  2019's VoteNet), then refined by a second PointNet that sees the points near the vote in
  coordinates relative to it (Frustum PointNets' centre refinement), rather than regressed from the
  pooled feature (`head="global"`, the paper's). The target is where the gripper is in s_{i+1}: read
  off the points there (why, with the figures: docs/design/vote_head.md).
- `anchor` (off by default; with the vote head): the hand's measured position in s_i
  (proprioception: the dataset's and environment's `ee_pose`) votes for the position beside the
  future points, with its own learned offset and weight. Meant for the grasp or release in place,
  where the target is where the hand already is (kept opt-in, without a gain:
  docs/design/vote_head.md).
- `proprio`: the robot's gripper state in s_i (its proprioception) joins the features, and with
  `change` so does the share of each cloud that changed (the experts open and close in place: a
  toggle is a keyframe where only the fingers move; why: docs/design/vote_head.md).
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np
import torch
from pydantic import Field
from torch import nn

from dataengine.api import InputError

from .actions import OUT_DIM
from .base import Flag, PolicyConfig, PolicyModule, Size, Sized, SizeList
from .mlp import mlp
from .states import (
    CHANGED_SHARE,
    CLOUD_CENTRE,
    CLOUD_SCALE,
    State,
    cache_changes,
    gripper_closed_now,
    hand_now,
    relative_noise,
    sample_cloud,
    sample_with_change,
)
from .text import TEXT_DIM

HEADS = ("vote", "global")
HAND_DIM = 9             # the hand's pose as the anchor reads it: position, two rotation columns (hand_now)
LOCAL_RADIUS = 0.25      # network units (15 cm): the refinement's view around the vote, the hand and fingers


def moved_share(state: State, other: State) -> float:
    """The square root of the share of `state`'s cloud that changed against `other` (change_feature
    >= 0.5): about 0.2-0.3 when the arm moved, under 0.1 when only the fingers did (a gripper toggle)."""
    change = state.change_against(other)
    return float(np.sqrt((change >= 0.5).mean())) if len(change) else 1.0


class PointNetEncoder(nn.Module):
    """[B, N, in_dim] points -> per-point features [B, N, widths[-1]] and the global feature
    [B, 2 * widths[-1]] (max and mean over the points)."""

    def __init__(self, widths=(64, 128, 256), in_dim: int = 6):
        super().__init__()
        layers, d = [], in_dim
        for i, w in enumerate(widths):
            layers.append(nn.Linear(d, w))         # per point (a matmul: far faster than Conv1d(k=1) on CPU)
            if i < len(widths) - 1:
                layers.append(nn.ReLU())
            d = w
        self.net = nn.Sequential(*layers)
        self.point_dim, self.out_dim = d, 2 * d

    def forward(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        f = self.net(points)
        return f, torch.cat([f.max(dim=1).values, f.mean(dim=1)], dim=1)


class PointNetIDConfig(PolicyConfig):
    """`--model pointnet_id`. `camera` is stored (the run's first camera) but not read: the clouds
    come from every camera of the run."""
    presets: ClassVar[dict[str, dict[str, Any]]] = {     # points per state, per-point MLP widths, MLP width
        "tiny": dict(points=256, widths=(32, 64, 128), hidden=128),
        "cpu": dict(points=1024, widths=(64, 128, 256), hidden=256),
        "paper": dict(points=8192, widths=(64, 128, 256, 1024), hidden=512),
    }

    model: Literal["pointnet_id"] = "pointnet_id"
    points: int | None = Sized("points per state (the preset's by default)", flag=True, ge=1, le=65536)
    widths: SizeList | None = Sized("the per-point MLP's widths")
    hidden: Size | None = Sized("the MLP heads' hidden width")
    refine_points: int | None = Field(None, ge=1, le=131072,
                                      description="the refinement's points (default: twice `points`)")
    head: Literal["vote", "global"] = Flag(
        "vote", "the position/orientation head: vote (default: the future points vote) or global "
                "(the paper's MLP on the pooled features)")
    change: bool = Flag(True, "each point also carries its distance to the other state's cloud "
                              "(--no-change leaves it out)")
    anchor: bool = Flag(False, "the hand's current position (the samples' ee_pose) votes beside the future "
                               "points (opt-in: docs/design/vote_head.md)")

    def build(self) -> PointCloudID:
        return PointCloudID(**self.sizes(), noise=self.noise, head=self.head, change=self.change,
                            proprio=self.proprio, refine_points=self.refine_points, anchor=self.anchor)

    def variant(self) -> str:
        return ("/global" if self.head == "global" else "") + ("" if self.change else "/no-change") \
            + ("/anchor" if self.anchor and self.head == "vote" else "")

    def check_trainable(self) -> None:
        # the model ignores the anchor without the vote head; a new run asking for both is a mistake
        if self.anchor and self.head == "global":
            raise InputError("--anchor is a vote beside the future points': it needs --head vote")


class PointCloudID(PolicyModule):
    needs_future = True
    draws = 8              # point draws averaged per action when acting (run_folder.LoadedPolicy.act)

    def __init__(self, points: int = 1024, widths=(64, 128, 256), hidden: int = 256, noise: float = 0.2,
                 head: str = "vote", change: bool = True, proprio: bool = True, refine_points: int | None = None,
                 anchor: bool = False):
        super().__init__()
        if head not in HEADS:
            raise ValueError(f"pointnet_id: head {head!r} unknown; known: {', '.join(HEADS)}")
        self.points, self.noise, self.head_kind, self.change = int(points), float(noise), head, bool(change)
        self.proprio, self.anchor = bool(proprio), bool(anchor) and head == "vote"
        self.refine_points = int(refine_points) if refine_points else 2 * self.points
        self.encoder = PointNetEncoder(tuple(widths), in_dim=7 if self.change else 6)
        joined = 3 * self.encoder.out_dim + TEXT_DIM + (2 if self.change else 0) + (1 if self.proprio else 0)
        self.head = mlp(joined, hidden, OUT_DIM)
        if head == "vote":
            self.context = nn.Linear(joined, hidden)
            self.vote = mlp(self.encoder.point_dim + hidden, hidden, 3 + 6 + 1, layers=3)
            self.local = PointNetEncoder(tuple(widths), in_dim=self.encoder.net[0].in_features)
            self.refine = mlp(self.local.out_dim + hidden, hidden, 3 + 6 + 1)
            if self.anchor:     # the hand's vote: offset, rotation correction, weight (from the context and the pose)
                self.anchor_vote = mlp(hidden + HAND_DIM, hidden, 3 + 6 + 1)
        # the action codec's position normalisation (set by training, stored in the checkpoint): votes
        # are cloud coordinates, the loss and the codec want normalised positions
        self.register_buffer("position_mean", torch.zeros(3))
        self.register_buffer("position_spread", torch.ones(3))

    def set_position_normalisation(self, mean, spread) -> None:
        self.position_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.position_spread.copy_(torch.as_tensor(spread, dtype=torch.float32))

    def prepare(self, pairs: list, progress: bool = False) -> None:
        """Before training: every pair's change features at once, without keeping the KD-trees."""
        if self.change:
            cache_changes([(p.now, p.future) for p in pairs], progress)

    def inputs(self, now: list[State], future: list[State], rng: np.random.Generator, train: bool) -> dict:
        out = {"now": self._clouds(now, future, rng, train), "future": self._clouds(future, now, rng, train)}
        if self.change:
            out["moved"] = torch.tensor([[moved_share(a, b), moved_share(b, a)] for a, b in zip(now, future)])
        if self.proprio:
            out["closed_now"] = torch.from_numpy(gripper_closed_now(now))
        if self.anchor:
            out["hand"] = torch.from_numpy(hand_now(now))
        if self.head_kind == "vote":        # the refinement's own, denser draw, half from what changed
            out["near"] = self._clouds(future, now, rng, train, self.refine_points, share=0.5)
        return out

    def _clouds(self, states: list[State], others: list[State], rng, train: bool, n: int | None = None,
                share: float = CHANGED_SHARE) -> torch.Tensor:
        out, n = [], n or self.points
        for s, other in zip(states, others):
            pts = sample_with_change(s, other, n, rng, share) if self.change else sample_cloud(s.cloud(), n, rng)
            if train:
                pts[:, :3] = relative_noise(pts[:, :3], self.noise, rng)
            out.append(pts)
        return torch.from_numpy(np.stack(out).astype(np.float32))

    def forward(self, inputs: dict, text: torch.Tensor) -> torch.Tensor:
        (_, a), (fb, b) = self.encoder(inputs["now"]), self.encoder(inputs["future"])
        joined = torch.cat([a, b, b - a, text] + ([inputs["moved"]] if self.change else [])
                           + ([inputs["closed_now"]] if self.proprio else []), dim=1)
        out = self.head(joined)
        if self.head_kind == "global":
            return out
        ctx = torch.relu(self.context(joined))[:, None].expand(-1, fb.shape[1], -1)
        target, rotation = self._vote(inputs, fb, ctx)
        fine, turn, grip = self._refine(inputs["near"], target, ctx[:, 0])
        world = (target + fine) * float(CLOUD_SCALE) + torch.from_numpy(CLOUD_CENTRE)
        position = (world - self.position_mean) / self.position_spread
        return torch.cat([position, rotation + turn, out[:, 9:10] + grip, out[:, 10:]], dim=1)

    def _vote(self, inputs: dict, fb: torch.Tensor, ctx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The future points' votes (each point: an offset from itself to the target, a rotation and a
        weight), and with `anchor` the hand's own (its pose plus a correction): [B, 3] position
        (cloud coordinates) and [B, 6] rotation, the softmax-weighted means of the votes."""
        v = self.vote(torch.cat([fb, ctx], dim=2))                         # [B, N, 10]
        logits, positions, rotations = v[..., 9], inputs["future"][..., :3] + v[..., :3], v[..., 3:9]
        rotation = (torch.softmax(logits, dim=1)[..., None] * rotations).sum(1)
        if self.anchor:     # the hand votes for a position only: its rotation mixed in cost 20-50 degrees
            hand = inputs["hand"]                                          # [B, 9]: position, two columns
            a = self.anchor_vote(torch.cat([ctx[:, 0], hand], dim=1))
            logits = torch.cat([logits, a[:, 9:]], dim=1)
            positions = torch.cat([positions, (hand[:, :3] + a[:, :3])[:, None]], dim=1)
        w = torch.softmax(logits, dim=1)[..., None]                        # each vote's say
        return (w * positions).sum(1), rotation

    def _refine(self, points: torch.Tensor, coarse: torch.Tensor, ctx: torch.Tensor):
        """A second look around the vote (Frustum PointNets' centre refinement): the future points
        within LOCAL_RADIUS of it, in coordinates relative to it, through their own PointNet; the
        residual position (within the radius), a rotation correction and a gripper-logit correction
        (the fingers' opening is plain in these coordinates). Relative coordinates make
        the gripper's shape the same wherever it is, so a small residual is what is regressed."""
        rel = (points[..., :3] - coarse.detach()[:, None]) / LOCAL_RADIUS
        near = (rel.norm(dim=2, keepdim=True) < 1).float()                  # [B, N, 1]
        f, _ = self.local(torch.cat([rel, points[..., 3:]], dim=2))
        pooled = torch.cat([(f - 1e4 * (1 - near)).max(dim=1).values,
                            (f * near).sum(1) / near.sum(1).clamp(min=1)], dim=1)
        pooled = pooled * (near.sum(1) > 0).float()                         # nothing near: no correction
        r = self.refine(torch.cat([pooled, ctx], dim=1))
        return torch.tanh(r[:, :3]) * LOCAL_RADIUS, r[:, 3:9], r[:, 9:]
