"""The paper's Table 2 on this project's data: 4D generation scored as RGB, depth, normals and
point clouds, for each held-out clip, K sampled futures from its first frame and instruction.

    world-model evaluate RUN DATA --table 2 [--samples-per-clip K] [--clips N] [--split val]
                         --json OUT [--report DIR]

Methods in the same run, on the same clips and seeds: the trained model, copying the first frame
(the strongest simple baseline), and an oracle that uses the ground-truth depth and normals (the
ceiling of the point-cloud metric; its RGB and depth scores are perfect by construction).
Metrics over every valid pixel of frames 1.. (frame 0 is given):
- RGB: PSNR and SSIM (torchmetrics);
- depth: predicted depth is relative (0 = near); one least-squares scale and shift per clip maps
  it to the clip's metric depth (`reconstruct.metrics.align_scale_shift`), then AbsRel, delta1,
  delta2;
- normals: mean and median angle, % under 11.25 degrees;
- point clouds: Chamfer L1 (m) between the world-frame point clouds back-projected from the aligned
  predicted depth and from the true depth with the clip's K and poses, up to 2,000 points per
  frame (a fixed generator). The BiNI refinement (`world-model reconstruct`) is not run here.
Domains: "synthetic" (PyBullet, procedural sources) and "real" (videos, logs, LeRobot), from each
sample's provenance.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from world_model.reconstruct import metrics as R

SYNTHETIC_SOURCES = ("pybullet", "procedural")
METRICS = ("psnr", "ssim", "abs_rel", "delta1", "delta2", "normal_mean", "normal_median", "normal_11",
           "chamfer_l1")
POINTS_PER_FRAME = 2000


def rgb_scores(pred: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    """PSNR and SSIM over frames 1.. of uint8 [T, H, W, 3] videos."""
    from torchmetrics.functional.image import peak_signal_noise_ratio, structural_similarity_index_measure

    p = torch.from_numpy(pred[1:]).permute(0, 3, 1, 2).float() / 255
    g = torch.from_numpy(gt[1:]).permute(0, 3, 1, 2).float() / 255
    return {"psnr": float(peak_signal_noise_ratio(p, g, data_range=1.0)),
            "ssim": float(structural_similarity_index_measure(p, g, data_range=1.0))}


def depth_scores(rel: np.ndarray, gt: np.ndarray) -> tuple[dict[str, float], np.ndarray]:
    """AbsRel, delta1, delta2 of relative depth after one scale-shift per clip (frames 1..); and the
    aligned depth."""
    ok = gt > 0
    ok[0] = False
    s, t = R.align_scale_shift(rel, gt, ok)
    aligned = s * rel + t
    return {"abs_rel": R.abs_rel(aligned, gt, ok), "delta1": R.delta1(aligned, gt, ok),
            "delta2": R.delta2(aligned, gt, ok)}, aligned


def normal_scores(pred: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    m = R.normal_metrics(pred[1:], gt[1:])
    return {"normal_mean": m["mean_deg"], "normal_median": m["median_deg"], "normal_11": m["pct_11_25"]}


def point_cloud(depth: np.ndarray, valid: np.ndarray, K: np.ndarray, poses: np.ndarray,
                rng: np.random.Generator) -> np.ndarray:
    """World-frame points of frames 1.., at most POINTS_PER_FRAME per frame."""
    from dataengine import geometry

    out = []
    for t in range(1, depth.shape[0]):
        pts = geometry.backproject(np.where(valid[t], depth[t], 0.0), K)[valid[t]]
        if len(pts) > POINTS_PER_FRAME:
            pts = pts[rng.choice(len(pts), POINTS_PER_FRAME, replace=False)]
        out.append(geometry.transform_points(poses[t], pts))
    return np.concatenate(out) if out else np.zeros((0, 3))


def score_clip(pred: dict[str, np.ndarray], truth: dict[str, np.ndarray], seed: int) -> dict[str, float]:
    """Every Table 2 metric for one prediction (rgb uint8, relative depth, normals) of one clip."""
    scores = rgb_scores(pred["rgb"], truth["rgb"])
    if truth.get("depth") is not None:
        d, aligned = depth_scores(pred["depth"], truth["depth"])
        scores.update(d)
        valid = (truth["depth"] > 0) & (aligned > 0)
        rng = np.random.default_rng(seed)
        a = point_cloud(aligned, valid, truth["K"], truth["poses"], rng)
        b = point_cloud(truth["depth"], truth["depth"] > 0, truth["K"], truth["poses"], rng)
        scores["chamfer_l1"] = R.chamfer_l1(a, b) if len(a) and len(b) else float("nan")
    if truth.get("normal") is not None:
        scores.update(normal_scores(pred["normal"], truth["normal"]))
    return {m: float(scores.get(m, float("nan"))) for m in METRICS}


def truth_of(item: dict) -> dict:
    meta = json.loads(item["meta"]) if "meta" in item else {}
    source = meta.get("provenance", {}).get("source", {}).get("type", "")
    return {"rgb": item["rgb"].permute(0, 2, 3, 1).numpy(),
            "depth": item["depth"][:, 0].numpy().astype(np.float64)
            if "depth" in item and item.get("depth_kind") == "metric" else None,
            "normal": item["normal"].permute(0, 2, 3, 1).numpy() if "normal" in item else None,
            "K": item["K"].numpy().astype(np.float64), "poses": item["T_world_cam"].numpy().astype(np.float64),
            "domain": "synthetic" if source in SYNTHETIC_SOURCES else "real", "key": item["key"]}


def oracle(truth: dict) -> dict[str, np.ndarray]:
    """The ground truth as a prediction (relative depth from the true depth, near = 0)."""
    d = truth["depth"]
    rel = np.zeros_like(d) if d is None else (d - d[d > 0].min()) / max(np.ptp(d[d > 0]), 1e-9)
    normal = truth["normal"] if truth["normal"] is not None else np.zeros(truth["rgb"].shape, np.float32)
    return {"rgb": truth["rgb"], "depth": rel, "normal": normal}


def summarise(rows: list[dict]) -> dict:
    """Means per domain and method (and over all clips)."""
    out: dict[str, dict] = {}
    for domain in sorted({r["domain"] for r in rows}) + ["all"]:
        sel = [r for r in rows if domain == "all" or r["domain"] == domain]
        out[domain] = {}
        for method in dict.fromkeys(r["method"] for r in sel):
            vals = [r for r in sel if r["method"] == method]
            out[domain][method] = {m: _mean([v[m] for v in vals]) for m in METRICS}
            out[domain][method]["n"] = len(vals)
    return out


def _mean(values: list[float]) -> float:
    """Mean over the clips that have the metric (NaN: the clip lacks the modality); inf stays inf
    (identical RGB has infinite PSNR)."""
    vals = [v for v in values if not np.isnan(v)]
    return float(np.mean(vals)) if vals else float("nan")


def markdown(summary: dict) -> str:
    """The paper's layout: one row per method, RGB | depth | normals | point clouds columns."""
    head = ("| domain | method | n | PSNR ↑ | SSIM ↑ | AbsRel ↓ | δ1 ↑ | δ2 ↑ | normal mean ↓ | normal median ↓ "
            "| % < 11.25° ↑ | Chamfer L1 (m) ↓ |")
    lines = [head, "|" + "---|" * 13]
    for domain, methods in summary.items():
        for method, s in methods.items():
            f = lambda m, d=3: ("inf" if s[m] == np.inf else "-") if not np.isfinite(s[m]) else f"{s[m]:.{d}f}"  # noqa: E731,E501
            lines.append(f"| {domain} | {method} | {s['n']} | {f('psnr', 2)} | {f('ssim')} | {f('abs_rel')} | "
                         f"{f('delta1')} | {f('delta2')} | {f('normal_mean', 2)} | {f('normal_median', 2)} | "
                         f"{f('normal_11', 1)} | {f('chamfer_l1', 4)} |")
    return "\n".join(lines)


def evaluate_table2(run: Path, data: str, split: str | None = "val", samples_per_clip: int = 1,
                    clips: int | None = None, steps: int | None = None) -> dict:
    from dataengine import open_dataset
    from world_model.diffusion.evaluate import copy_first_frame, predict
    from world_model.diffusion.generate import load_run

    model, schedule, codec, text, cfg, ckpt = load_run(run)
    ds = open_dataset(data, split=split, modalities=["rgb", "depth", "normal"], num_frames=cfg["frames"],
                      resize=(cfg["height"], cfg["width"]), with_meta=True)
    rows, kept = [], []
    for i, item in enumerate(ds):
        if clips is not None and i >= clips:
            break
        truth = truth_of(item)
        for seed in range(samples_per_clip):
            pred = predict(model, schedule, codec, text, item, seed=seed, steps=steps)
            rows.append({"key": truth["key"], "domain": truth["domain"], "method": "model", "seed": seed,
                         **score_clip(pred, truth, seed)})
            if seed == 0:
                kept.append((truth, pred))
        for method, pred in (("copy first frame", copy_first_frame(item)), ("oracle (true D+N)", oracle(truth))):
            rows.append({"key": truth["key"], "domain": truth["domain"], "method": method, "seed": 0,
                         **score_clip(pred, truth, 0)})
    if not rows:
        from dataengine.errors import InputError

        raise InputError(f"{data}: no clips in split {split!r} to evaluate")
    summary = summarise(rows)
    return {"run": str(run), "checkpoint": ckpt.name, "data": str(data), "split": split,
            "samples_per_clip": samples_per_clip, "rows": rows, "summary": summary,
            "table": markdown(summary), "_videos": kept}
