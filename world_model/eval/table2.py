"""The paper's Table 2 on this project's data: 4D generation scored as RGB, depth, normals and
point clouds, for each held-out clip, K sampled futures from its first frame and instruction.

    world-model evaluate RUN DATA --table 2 [--samples-per-clip K] [--clips N] [--split val]
                         [--rgb-only RUN_RGB (--estimator DIR | --depth-weights DIR --normal-weights DIR)]
                         [--pointe RUN_PE] [--refine bini] --json OUT [--report DIR]

Methods in the same run, on the same clips and seeds (their keys in the JSON): the trained model
(`model`); copying the first frame (`copy_first_frame`, the strongest simple baseline); with
--rgb-only, the RGB-only twin with depth and normals estimated after the fact
(`rgb_only_estimators`, baselines/rgb_only.py: the paper's "video diffusion + post-hoc estimation");
with --pointe, the 4D point-cloud diffusion baseline (`pointe_4d`, world_model.pointe: only the
point-cloud column applies); and an oracle that uses the ground-truth depth and normals (`oracle`,
the ceiling of the point-cloud metric; its RGB and depth scores are perfect by construction).
Metrics over every valid pixel of frames 1.. (frame 0 is given):
- RGB: PSNR and SSIM (torchmetrics); FVD where fvd.py gives it;
- depth: predicted depth is relative (0 = near) or disparity (post-hoc Depth Anything); one
  least-squares scale and shift per clip maps it to the clip's metric depth, in depth or in inverse
  depth (`common.metrics.align_scale_shift`), then AbsRel, delta1, delta2;
- normals: mean and median angle, % under 11.25 degrees;
- point clouds: Chamfer L1 (m) between the world-frame point clouds back-projected from the aligned
  predicted depth (with --refine bini: from that depth refined by the BiNI reconstruction with the
  predicted normals, baselines/bini_refine.py) and from the true depth with the clip's K and
  poses, up to 2,000 points per frame (a fixed generator). 4D Point-E's T clouds are compared with
  the true clouds of the same T frames (world_model.pointe.clouds.cloud_frames).
Domains: "synthetic" (PyBullet, procedural sources) and "real" (videos, logs, LeRobot), from each
sample's provenance.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from world_model.common import metrics as R

SYNTHETIC_SOURCES = ("pybullet", "procedural")
METRICS = ("psnr", "ssim", "abs_rel", "delta1", "delta2", "normal_mean", "normal_median", "normal_11",
           "chamfer_l1")
POINTS_PER_FRAME = 2000
# The paper's row order; labels for the Markdown table (the JSON uses the keys).
METHODS = {"copy_first_frame": "copy first frame", "pointe_4d": "4D Point-E (CPU-sized)",
           "rgb_only_estimators": "RGB-only model + post-hoc estimators", "model": "RGB-DN model (ours)",
           "oracle": "oracle (true D+N)"}


@dataclass
class Baselines:
    """The optional baselines of one evaluation (None: not run)."""
    rgb_only: object | None = None      # baselines.rgb_only.RGBOnlyBaseline
    pointe: object | None = None        # world_model.pointe.sample.PointESampler
    refine: str | None = None           # "bini": point clouds from BiNI-refined depth

    @classmethod
    def build(cls, rgb_only=None, estimator=None, depth_weights=None, normal_weights=None, pointe=None,
              refine=None, device: str = "cpu") -> "Baselines":
        """From the command's options: run folders, estimator folders, "bini" or None."""
        from dataengine.api import InputError

        if rgb_only is None and (estimator or depth_weights or normal_weights):
            raise InputError("--estimator, --depth-weights and --normal-weights go with --rgb-only RUN")
        if refine not in (None, "none", "bini"):
            raise InputError(f"--refine {refine!r}: expected none or bini")
        out = cls(refine=None if refine == "none" else refine)
        if rgb_only is not None:
            from .baselines.posthoc import PosthocEstimators
            from .baselines.rgb_only import RGBOnlyBaseline

            out.rgb_only = RGBOnlyBaseline(rgb_only, PosthocEstimators(estimator, depth_weights, normal_weights,
                                                                       device))
        if pointe is not None:
            from world_model.pointe.sample import PointESampler

            out.pointe = PointESampler(pointe)
        return out


def rgb_scores(pred: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    """PSNR (common.metrics.psnr) and SSIM over frames 1.. of uint8 [T, H, W, 3] videos."""
    from torchmetrics.functional.image import structural_similarity_index_measure

    p = torch.from_numpy(pred[1:]).permute(0, 3, 1, 2).float() / 255
    g = torch.from_numpy(gt[1:]).permute(0, 3, 1, 2).float() / 255
    return {"psnr": R.psnr(p, g, data_range=1.0),
            "ssim": float(structural_similarity_index_measure(p, g, data_range=1.0))}


def depth_scores(rel: np.ndarray, gt: np.ndarray, kind: str = "relative") -> tuple[dict[str, float], np.ndarray]:
    """AbsRel, delta1, delta2 of relative depth after one scale-shift per clip (frames 1..); and the
    aligned depth (<= 0 where the alignment leaves no positive depth). `kind` "disparity": the scale
    and shift are fitted in inverse depth (as MiDaS evaluates), then inverted."""
    ok = gt > 0
    ok[0] = False
    if kind == "disparity":
        s, t = R.align_scale_shift(rel, np.where(ok, 1.0 / np.maximum(gt, 1e-9), 0.0), ok)
        inv = s * rel + t
        aligned = np.where(inv > 1e-6, 1.0 / np.maximum(inv, 1e-6), 0.0)
    else:
        s, t = R.align_scale_shift(rel, gt, ok)
        aligned = s * rel + t
    m = ok & (aligned > 0) if kind == "disparity" else ok
    return {"abs_rel": R.abs_rel(aligned, gt, m), "delta1": R.delta1(aligned, gt, m),
            "delta2": R.delta2(aligned, gt, m)}, aligned


def normal_scores(pred: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    m = R.normal_metrics(pred[1:], gt[1:])
    return {"normal_mean": m["mean_deg"], "normal_median": m["median_deg"], "normal_11": m["pct_11_25"]}


def point_cloud(depth: np.ndarray, valid: np.ndarray, K: np.ndarray, poses: np.ndarray,
                rng: np.random.Generator, frames=None) -> np.ndarray:
    """World-frame points of frames 1.. (or of `frames`), at most POINTS_PER_FRAME per frame."""
    from dataengine.api import geometry

    out = []
    for t in (range(1, depth.shape[0]) if frames is None else frames):
        pts = geometry.backproject(np.where(valid[t], depth[t], 0.0), K)[valid[t]]
        if len(pts) > POINTS_PER_FRAME:
            pts = pts[rng.choice(len(pts), POINTS_PER_FRAME, replace=False)]
        out.append(geometry.transform_points(poses[t], pts))
    return np.concatenate(out) if out else np.zeros((0, 3))


def _chamfer(a: np.ndarray, b: np.ndarray) -> float:
    return R.chamfer_l1(a, b) if len(a) and len(b) else float("nan")


def score_clip(pred: dict[str, np.ndarray], truth: dict[str, np.ndarray], seed: int,
               refine: str | None = None) -> dict[str, float]:
    """Every Table 2 metric for one prediction (rgb uint8, relative or disparity depth (`depth_kind`),
    normals) of one clip; with refine="bini" the point clouds come from BiNI-refined depth, and the
    row also holds `chamfer_l1_backprojected` and `refine_seconds`."""
    scores = rgb_scores(pred["rgb"], truth["rgb"])
    if truth.get("depth") is not None:
        d, aligned = depth_scores(pred["depth"], truth["depth"], pred.get("depth_kind", "relative"))
        scores.update(d)
        rng = np.random.default_rng(seed)
        b = point_cloud(truth["depth"], truth["depth"] > 0, truth["K"], truth["poses"], rng)
        a = point_cloud(aligned, (truth["depth"] > 0) & (aligned > 0), truth["K"], truth["poses"], rng)
        scores["chamfer_l1"] = _chamfer(a, b)
        if refine == "bini":
            from .baselines.bini_refine import refine_depth

            refined, secs = refine_depth(pred["rgb"], np.where(truth["depth"] > 0, aligned, 0.0), pred["normal"],
                                         truth["K"], truth["poses"])
            r = point_cloud(refined, refined > 0, truth["K"], truth["poses"], np.random.default_rng(seed))
            scores.update(chamfer_l1_backprojected=scores["chamfer_l1"], chamfer_l1=_chamfer(r, b),
                          refine_seconds=secs)
    if truth.get("normal") is not None:
        scores.update(normal_scores(pred["normal"], truth["normal"]))
    extra = {k: float(v) for k, v in scores.items() if k not in METRICS}
    return {**{m: float(scores.get(m, float("nan"))) for m in METRICS}, **extra}


def pointe_scores(clouds: list[np.ndarray], frames: np.ndarray, truth: dict, seed: int) -> dict[str, float]:
    """4D Point-E: only Chamfer L1, between its T clouds and the true clouds of the same frames."""
    out = {m: float("nan") for m in METRICS}
    if truth.get("depth") is not None:
        b = point_cloud(truth["depth"], truth["depth"] > 0, truth["K"], truth["poses"],
                        np.random.default_rng(seed), frames=frames)
        out["chamfer_l1"] = _chamfer(np.concatenate(clouds), b)
    return out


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
    """Means per domain and method (and over all clips), methods in the paper's order."""
    out: dict[str, dict] = {}
    order = lambda m: list(METHODS).index(m) if m in METHODS else len(METHODS)  # noqa: E731
    for domain in sorted({r["domain"] for r in rows}) + ["all"]:
        sel = [r for r in rows if domain == "all" or r["domain"] == domain]
        out[domain] = {}
        for method in sorted(dict.fromkeys(r["method"] for r in sel), key=order):
            vals = [r for r in sel if r["method"] == method]
            out[domain][method] = {m: _mean([v[m] for v in vals]) for m in METRICS}
            out[domain][method]["n"] = len(vals)
    return out


def _mean(values: list[float]) -> float:
    """Mean over the clips that have the metric (NaN: the clip lacks the modality); inf stays inf
    (identical RGB has infinite PSNR)."""
    vals = [v for v in values if not np.isnan(v)]
    return float(np.mean(vals)) if vals else float("nan")


# Table 2's Markdown header; the separator row is made from the same list, so they cannot disagree
COLUMNS = ("domain", "method", "n", "FVD ↓", "SSIM ↑", "PSNR ↑", "AbsRel ↓", "δ1 ↑", "δ2 ↑", "normal mean ↓",
           "normal median ↓", "% < 11.25° ↑", "Chamfer L1 (m) ↓")


def markdown(summary: dict) -> str:
    """The paper's layout: one row per method, RGB | depth | normals | point clouds columns ("-": the
    column does not apply, e.g. 4D Point-E's RGB, or FVD without I3D weights)."""
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for domain, methods in summary.items():
        for method, s in methods.items():
            def f(m, d=3):
                v = s.get(m, float("nan"))
                return ("inf" if v == np.inf else "-") if not np.isfinite(v) else f"{v:.{d}f}"
            lines.append(f"| {domain} | {METHODS.get(method, method)} | {s['n']} | {f('fvd', 1)} | {f('ssim')} | "
                         f"{f('psnr', 2)} | {f('abs_rel')} | {f('delta1')} | {f('delta2')} | {f('normal_mean', 2)} | "
                         f"{f('normal_median', 2)} | {f('normal_11', 1)} | {f('chamfer_l1', 4)} |")
    return "\n".join(lines)


def _row(truth: dict, method: str, seed: int, scores: dict, seconds: float) -> dict:
    return {"key": truth["key"], "domain": truth["domain"], "method": method, "seed": seed,
            "seconds": round(seconds, 3), **scores}


def _clip_rows(item, truth, samples_per_clip, steps, predict_model, extra: Baselines, kept: list,
               fvd) -> list[dict]:
    """Every method's rows for one clip: K seeds for the sampled methods, one for the others; their
    RGB videos (and the true clip's) go to the FVD set."""
    from world_model.diffusion.moving_pixels import copy_first_frame

    rows = []
    fvd.add("truth", truth["rgb"])
    for seed in range(samples_per_clip):
        t0 = time.perf_counter()
        pred = predict_model(item, seed)
        rows.append(_row(truth, "model", seed, score_clip(pred, truth, seed, extra.refine), time.perf_counter() - t0))
        fvd.add("model", pred["rgb"])
        if seed == 0:
            kept.append((truth, pred))
        if extra.rgb_only is not None:
            t0 = time.perf_counter()
            p = extra.rgb_only.predict(item, seed, steps)
            rows.append(_row(truth, "rgb_only_estimators", seed, score_clip(p, truth, seed, extra.refine),
                             time.perf_counter() - t0))
            fvd.add("rgb_only_estimators", p["rgb"])
        if extra.pointe is not None:
            t0 = time.perf_counter()
            clouds = extra.pointe.sample(item, seed, steps)
            rows.append(_row(truth, "pointe_4d", seed, pointe_scores(clouds, extra.pointe.frames(
                truth["rgb"].shape[0]), truth, seed), time.perf_counter() - t0))
    for method, fn in (("copy_first_frame", lambda: copy_first_frame(item)), ("oracle", lambda: oracle(truth))):
        t0 = time.perf_counter()
        pred = fn()
        rows.append(_row(truth, method, 0, score_clip(pred, truth, 0, extra.refine), time.perf_counter() - t0))
        fvd.add(method, pred["rgb"])
    return rows


def evaluate_table2(run: Path, data: str, split: str | None = "val", samples_per_clip: int = 1,
                    clips: int | None = None, steps: int | None = None, i3d: Path | None = None,
                    extra: Baselines | None = None, progress: bool = False) -> dict:
    """Every method's rows, means and table; `i3d`: local I3D weights for FVD (fvd.py; without
    them FVD is skipped and says so); `extra`: the optional baselines."""
    from tqdm import tqdm

    from dataengine import open_dataset
    from dataengine.api import InputError
    from world_model.diffusion.clip_checks import check_clip
    from world_model.diffusion.runs import load_pipeline

    from .fvd import FVDSet

    extra, fvd = extra or Baselines(), FVDSet(i3d)
    pipe = load_pipeline(run)
    cfg, ckpt = pipe.config, pipe.checkpoint
    if pipe.modalities != ("rgb", "depth", "normal"):
        raise InputError(f"{run}: learnt {', '.join(pipe.modalities)} only; Table 2 scores an RGB-DN run "
                         "(an RGB-only twin goes to --rgb-only)")
    if extra.rgb_only is not None:
        extra.rgb_only.check_size((cfg["frames"], cfg["height"], cfg["width"]))
    ds = open_dataset(data, split=split, modalities=["rgb", "depth", "normal"], num_frames=cfg["frames"],
                      resize=(cfg["height"], cfg["width"]), with_meta=True)
    predict_model = lambda item, seed: pipe.predict_clip(item, seed=seed, steps=steps,  # noqa: E731
                                                         where=f"{run} ({ckpt.name})")
    rows, kept, t0 = [], [], time.perf_counter()
    for i, item in enumerate(tqdm(ds, total=clips, unit="clip", desc="table 2", disable=not progress)):
        if clips is not None and i >= clips:
            break
        check_clip(item, cfg["frames"], str(data))     # finite, and no frames repeated to fill it
        rows += _clip_rows(item, truth_of(item), samples_per_clip, steps, predict_model, extra, kept, fvd)
    if not rows:
        raise InputError(f"{data}: no clips in split {split!r} to evaluate")
    summary, fvd_scores = summarise(rows), fvd.scores()
    for method, value in fvd_scores.items():     # FVD is over a method's set of videos: all clips only
        if method in summary["all"] and isinstance(value, float):
            summary["all"][method]["fvd"] = value
    return {"run": str(run), "checkpoint": ckpt.name, "data": str(data), "split": split,
            "samples_per_clip": samples_per_clip, "clips": len(kept), "seconds": round(time.perf_counter() - t0, 1),
            "refine": extra.refine, "baselines": _describe(extra), "fvd": fvd_scores, "rows": rows, "summary": summary,
            "table": markdown(summary), "_videos": kept}


def _describe(extra: Baselines) -> dict:
    out = {}
    if extra.rgb_only is not None:
        out["rgb_only_estimators"] = extra.rgb_only.describe()
    if extra.pointe is not None:
        out["pointe_4d"] = {"checkpoint": str(extra.pointe.checkpoint), "parameters": extra.pointe.parameters,
                            "frames": extra.pointe.cfg.frames, "points_per_frame": extra.pointe.cfg.points}
    return out
