"""The offline stand-in for the paper's post-hoc estimators (RollingDepth / Marigold): a small per-frame
RGB -> depth + normals U-Net trained on the same training shards as the world model, with the same
budget (the same optimizer steps over batches of the same clips).

Why a trained stand-in: Depth Anything and Marigold need weights that are not on this machine; the
geometric estimators (normals from metric depth) need the depth that the RGB-only model does not
give. Trained in-domain on exact PyBullet depth and normals, it is, if anything, a kinder estimator
than a general-purpose one would be on these renders.

Losses: depth is affine-invariant as Depth Anything / Marigold are (MiDaS's scale-and-shift-invariant
loss: per frame, the least-squares scale and shift of the prediction onto the true depth normalised
to [0, 1], then L1); normals: 1 - cosine on pixels with a true normal. Its depth comes out per frame
up to an affine map; `estimate` aligns each frame to the previous one and maps the clip to [0, 1]
(dataengine.estimators.temporal, as the learned estimators do): relative depth, 0 = near.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from dataengine.api import InputError

from .frame_net import FrameNet


@dataclass(frozen=True)
class FrameEstimatorConfig:
    clip_frames: int = 9
    height: int = 32
    width: int = 32
    batch_size: int = 4            # clips per step (every frame of each), as the world model's batch
    channels: int = 24
    lr: float = 1e-3
    seed: int = 0


def ssi_l1(pred: torch.Tensor, depth: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Scale-and-shift-invariant L1 per frame (MiDaS) against depth normalised to [0, 1] per frame:
    the least-squares (s, t) of each frame in closed form (differentiable), batched over frames."""
    m = valid.flatten(1).float()
    d, x = depth.flatten(1), pred.flatten(1)
    big = torch.finfo(d.dtype).max
    lo = torch.where(m > 0, d, big).amin(1, keepdim=True)
    hi = torch.where(m > 0, d, -big).amax(1, keepdim=True)
    y = (d - lo) / (hi - lo).clamp_min(1e-6)
    n, sx, sy = m.sum(1), (m * x).sum(1), (m * y).sum(1)
    sxx, sxy = (m * x * x).sum(1), (m * x * y).sum(1)
    det = (n * sxx - sx * sx).clamp_min(1e-9)
    s, t = (n * sxy - sx * sy) / det, (sxx * sy - sx * sxy) / det
    err = ((s[:, None] * x + t[:, None] - y).abs() * m).sum(1)
    keep = n >= 2
    return (err[keep] / n[keep]).mean() if keep.any() else pred.sum() * 0


def normal_loss(pred: torch.Tensor, normal: torch.Tensor) -> torch.Tensor:
    ok = normal.norm(dim=1) > 0.5
    cos = (pred * normal).sum(1)
    return (1 - cos[ok]).mean() if ok.any() else pred.sum() * 0


def _frames(items: list[dict]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    rgb = torch.cat([i["rgb"] for i in items]).float() / 127.5 - 1
    depth = torch.cat([i["depth"][:, 0] for i in items]).float()
    normal = torch.cat([i["normal"] for i in items]).float()
    return rgb, depth, normal


def load_training_clips(data, cfg: FrameEstimatorConfig) -> list[dict]:
    from dataengine import open_dataset

    ds = open_dataset(str(data), split="train", modalities=["rgb", "depth", "normal"],
                      num_frames=cfg.clip_frames, resize=(cfg.height, cfg.width))
    clips = [i for i in ds if "depth" in i and "normal" in i and i.get("depth_kind", "metric") == "metric"]
    if not clips:
        raise InputError(f"{data}: no training clips with metric depth and normals for the frame estimator")
    return clips


def train_frame_estimator(data, out: Path, cfg: FrameEstimatorConfig = FrameEstimatorConfig(),
                          max_steps: int = 500, progress: bool = True) -> list[dict]:
    """Train on DATA's train split; the checkpoint and metrics.jsonl go to the new folder OUT."""
    from tqdm import tqdm

    from dataengine.api import save_checkpoint

    out = Path(out)
    if (out / "checkpoints").exists():
        raise InputError(f"{out}: holds a frame-estimator run already; choose another folder")
    clips = load_training_clips(data, cfg)
    torch.manual_seed(cfg.seed)
    net, rng = FrameNet(cfg.channels), np.random.default_rng(cfg.seed)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=1e-4)
    out.mkdir(parents=True, exist_ok=True)
    rows, t0 = [], time.perf_counter()
    with open(out / "metrics.jsonl", "w") as log:
        for step in tqdm(range(1, max_steps + 1), unit="step", desc="frame estimator", disable=not progress):
            rgb, depth, normal = _frames([clips[i] for i in rng.integers(0, len(clips), cfg.batch_size)])
            d, n = net(rgb)
            ld, ln = ssi_l1(d, depth, depth > 0), normal_loss(n, normal)
            opt.zero_grad(set_to_none=True)
            (ld + ln).backward()
            opt.step()
            rows.append({"step": step, "depth": float(ld.detach()), "normal": float(ln.detach()),
                         "seconds": round(time.perf_counter() - t0, 3)})
            log.write(json.dumps(rows[-1]) + "\n")
    save_checkpoint(out, max_steps, {"model": net.state_dict()},
                    {"frame_estimator": asdict(cfg), "data": str(data),
                     "parameters": sum(p.numel() for p in net.parameters())}, {"step": max_steps})
    return rows


class FrameEstimator:
    """A trained stand-in, loaded from its folder: `estimate(rgb, K)` as the post-hoc path calls it."""

    def __init__(self, folder: Path):
        """FOLDER's newest checkpoint, opened as frame_estimator_config.RUN_KIND
        (world_model/common/run_folder.py)."""
        from world_model.common.run_folder import open_run

        from .frame_estimator_config import RUN_KIND

        opened = open_run(folder, RUN_KIND)
        self.cfg = FrameEstimatorConfig(**opened.typed.frame_estimator.model_dump())
        self.net = FrameNet(self.cfg.channels)
        self.net.load_state_dict(opened.tensors["model"])
        self.net.eval()
        self.identity = {"name": "frame_estimator (offline stand-in)", "checkpoint": str(opened.checkpoint),
                         "parameters": opened.typed.parameters}

    @torch.no_grad()
    def estimate(self, rgb: np.ndarray, K: np.ndarray) -> dict:
        from dataengine.api import align_windows, normalise_clip

        d, n = self.net(torch.from_numpy(rgb).permute(0, 3, 1, 2).float() / 127.5 - 1)
        d = d.numpy().astype(np.float64)
        rel = normalise_clip(align_windows([(t, d[t:t + 1]) for t in range(len(d))], len(d)))
        return {"depth": rel.astype(np.float64), "depth_kind": "relative",
                "normal": n.permute(0, 2, 3, 1).numpy()}
