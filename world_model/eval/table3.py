"""The paper's Table 3 on this project's data: monocular video to 4D, scored as novel views.

    world-model evaluate RUN DATA --table 3 [--source-camera front] [--views overhead left_shoulder]
                         [--samples-per-clip K] [--clips N] [--estimator DIR | --depth-weights DIR
                         --normal-weights DIR] --json OUT [--report DIR]

For each held-out multi-camera episode (PyBullet shards store every camera with its K and poses):
the source camera's clip (front, as in the paper) gets depth and normals from each method, the 4D
reconstruction (`world_model.reconstruct.reconstruct_clip`: BiNI with the temporal terms) turns
them into per-frame world point clouds, and those are splatted (render.py, z-buffer, footprint
radius RADIUS) into every other camera of the episode, frame by frame, and compared with the
frames that camera really recorded: PSNR and SSIM (torchmetrics, all frames, holes count as
errors), LPIPS where its weights are local (lpips_local.py), coverage (pixels a point landed on)
and seconds per clip (prediction + reconstruction + rendering).

Methods, all given the same input: the source camera's RGB for every frame and its first frame's
metric depth and normals (the world model's own conditioning):
- `model`: the run's model reads the RGB video and samples depth and normals (video_to_4d.py);
- `estimators_only`: no world model. With --estimator / --depth-weights / --normal-weights, the
  post-hoc estimators of Table 2's baseline (baselines/posthoc.py); without them, what runs offline
  here: the first frame's depth held for every frame (no offline estimator gives depth from RGB)
  and normals from that depth (`geometry.depth_to_normals`, the `from_depth` estimator);
- `oracle`: the true depth and normals of every frame (the ceiling: what is left is occlusion,
  the splat footprint and what the source camera never saw).
Relative depth becomes metric by one scale and shift per clip fitted on frame 0, whose metric depth
is given (`reconstruct.depth_kind.fit_to_reference`); no method sees the true depth of frames 1...
"""

from __future__ import annotations

import contextlib
import time

import numpy as np
import torch

from dataengine.api import InputError

from .render import splat

METHODS = {"estimators_only": "estimators only", "model": "RGB-DN model (ours)",
           "oracle": "oracle (true depth + normals)"}
METRICS = ("psnr", "ssim", "lpips", "coverage")
RADIUS = 1


def episodes(ds, source_camera: str, views, limit: int | None) -> list[tuple[dict, dict]]:
    """[(source item, {camera: item})] of the episodes that have the source camera and a view."""
    by_episode: dict[str, dict] = {}
    for item in ds:
        by_episode.setdefault(str(item["episode_id"]), {})[str(item["camera"])] = item
    out = []
    for cams in by_episode.values():
        wanted = {c: it for c, it in cams.items() if c != source_camera and (not views or c in views)}
        if source_camera in cams and wanted:
            out.append((cams[source_camera], wanted))
        if limit is not None and len(out) >= limit:
            break
    return out


def _arrays(item: dict) -> dict:
    return {"rgb": item["rgb"].permute(0, 2, 3, 1).numpy(), "K": item["K"].numpy().astype(np.float64),
            "poses": item["T_world_cam"].numpy().astype(np.float64),
            "depth": item["depth"][:, 0].numpy().astype(np.float64) if "depth" in item else None,
            "normal": item["normal"].permute(0, 2, 3, 1).numpy().astype(np.float64) if "normal" in item else None,
            "valid": item["valid"][:, 0].numpy().astype(bool) if "valid" in item else None}


def static_estimate(src: dict) -> dict:
    """The offline estimators-only path: frame 0's depth for every frame, normals from it."""
    from dataengine.api import depth_to_normals

    T = src["rgb"].shape[0]
    normal = depth_to_normals(src["depth"][0], src["K"]).astype(np.float64)
    return {"depth": np.repeat(src["depth"][:1], T, 0), "depth_kind": "metric",
            "normal": np.repeat(normal[None], T, 0)}


def reconstruct(src: dict, geom: dict, valid=None):
    """Per-frame world points and colours of the source clip from a method's depth and normals."""
    from world_model.reconstruct import reconstruct_clip

    kind = geom["depth_kind"]
    reference = None
    if kind != "metric":      # one scale and shift per clip, fitted on frame 0 (given)
        reference = np.zeros_like(src["depth"])
        reference[0] = src["depth"][0]
    try:
        with _one_blas_thread():
            return reconstruct_clip(src["rgb"], geom["depth"], geom["normal"], src["K"], src["poses"],
                                    depth_kind=kind, reference_depth=reference, valid=valid)
    except ValueError as exc:
        raise InputError(f"reconstruction: {exc}") from None


def _one_blas_thread():
    """BiNI's coarsest multigrid level is a small dense Cholesky per iteration: with BLAS threads on a
    busy 2-core machine it ran 20x slower (0.13 s instead of 6 ms each, measured), so one thread."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:          # a transitive dependency (scikit-learn); without it, no limit
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")


def render_views(res, views: dict) -> dict:
    """{camera: uint8 [T, H, W, 3] renders, coverage} of a reconstruction in each view."""
    out = {}
    for cam, v in views.items():
        T, H, W = v["rgb"].shape[:3]
        frames = [splat(res.points[t], res.colors[t], v["K"], v["poses"][t], H, W, RADIUS) for t in range(T)]
        out[cam] = (np.stack([f.rgb for f in frames]), float(np.mean([f.mask.mean() for f in frames])))
    return out


def view_scores(pred: np.ndarray, gt: np.ndarray, coverage: float, lpips) -> dict:
    """PSNR (common.metrics.psnr), SSIM (torchmetrics; both over every frame), LPIPS (NaN when
    skipped), coverage."""
    from torchmetrics.functional.image import structural_similarity_index_measure

    from world_model.common.metrics import psnr

    p = torch.from_numpy(pred).permute(0, 3, 1, 2).float() / 255
    g = torch.from_numpy(gt).permute(0, 3, 1, 2).float() / 255
    return {"psnr": psnr(p, g, data_range=1.0),
            "ssim": float(structural_similarity_index_measure(p, g, data_range=1.0)),
            "lpips": lpips(pred, gt), "coverage": coverage}


def summarise(rows: list[dict]) -> dict:
    """Means per method over all views and clips ("all"), and per view; seconds per clip."""
    out: dict[str, dict] = {}
    order = lambda m: list(METHODS).index(m) if m in METHODS else len(METHODS)  # noqa: E731
    for view in ["all"] + sorted({r["view"] for r in rows}):
        out[view] = {}
        for method in sorted({r["method"] for r in rows}, key=order):
            sel = [r for r in rows if r["method"] == method and view in ("all", r["view"])]
            clips = {(r["key"], r["seed"]): r["seconds"] for r in sel}
            out[view][method] = {**{m: _mean([r[m] for r in sel]) for m in METRICS},
                                 "seconds": float(np.mean(list(clips.values()))), "n": len(clips)}
    return out


def _mean(values) -> float:
    vals = [v for v in values if not np.isnan(v)]
    return float(np.mean(vals)) if vals else float("nan")


def markdown(summary: dict) -> str:
    """The paper's Table 3 columns (PSNR, SSIM, LPIPS, time), plus coverage; "-": not computed."""
    lines = ["| views | method | clips | PSNR ↑ | SSIM ↑ | LPIPS ↓ | coverage | seconds per clip |",
             "|" + "---|" * 8]
    for view, methods in summary.items():
        for method, s in methods.items():
            f = lambda m, d=3: "-" if not np.isfinite(s[m]) else f"{s[m]:.{d}f}"  # noqa: E731
            lines.append(f"| {view} | {METHODS.get(method, method)} | {s['n']} | {f('psnr', 2)} | {f('ssim')} | "
                         f"{f('lpips')} | {f('coverage', 2)} | {f('seconds', 1)} |")
    return "\n".join(lines)


class Methods:
    """Each method's depth and normals for a source clip (see the module docstring)."""

    def __init__(self, run, steps: int | None, estimators=None):
        from world_model.diffusion.runs import load_pipeline

        self.pipe = load_pipeline(run)
        self.cfg, self.ckpt = self.pipe.config, self.pipe.checkpoint
        self.steps, self.estimators = steps, estimators

    def model_geometry(self, item: dict, seed: int) -> dict:
        from .video_to_4d import predict_geometry

        p = self.pipe
        g = predict_geometry(p.model, p.schedule, p.codec, p.text_encoder, item, seed=seed, steps=self.steps)
        return {**g, "depth_kind": "relative"}

    def estimator_geometry(self, src: dict) -> dict:
        if self.estimators is None:
            return static_estimate(src)
        est = self.estimators.estimate(src["rgb"], src["K"])
        return {"depth": est["depth"], "depth_kind": est["depth_kind"], "normal": est["normal"].astype(np.float64)}

    def describe(self) -> str:
        if self.estimators is None:
            return "offline: frame 0's depth held for every frame, normals from depth (no offline depth estimator)"
        return str(self.estimators.describe())


def _clip_rows(methods: Methods, src_item: dict, view_items: dict, samples_per_clip: int, lpips) -> tuple:
    """Every method's rows for one episode, and seed 0's renders (for the report)."""
    src = _arrays(src_item)
    if src["depth"] is None or src["normal"] is None:
        raise InputError(f"sample {src_item['key']}: Table 3 needs the source clip's depth and normals "
                         "(the first frame's are the model's conditioning)")
    views = {c: _arrays(it) for c, it in view_items.items()}
    runs = [("estimators_only", 0, lambda s: methods.estimator_geometry(src), None)]
    runs += [("model", seed, lambda s: methods.model_geometry(src_item, s), None) for seed in range(samples_per_clip)]
    runs += [("oracle", 0, lambda s: {"depth": src["depth"], "depth_kind": "metric", "normal": src["normal"]},
              src["valid"])]
    rows, renders = [], {}
    for method, seed, geometry, valid in runs:
        t0 = time.perf_counter()
        res = reconstruct(src, geometry(seed), valid)
        rendered = render_views(res, views)
        seconds = time.perf_counter() - t0
        for cam, (rgb, coverage) in rendered.items():
            rows.append({"key": str(src_item["key"]), "episode_id": str(src_item["episode_id"]), "view": cam,
                         "method": method, "seed": seed, "seconds": round(seconds, 3),
                         **view_scores(rgb, views[cam]["rgb"], coverage, lpips)})
        if seed == 0:
            renders[method] = {cam: rgb for cam, (rgb, _) in rendered.items()}
    return rows, {"key": str(src_item["key"]), "source": src["rgb"], "truth": {c: v["rgb"] for c, v in views.items()},
                  "renders": renders}


def evaluate_table3(run, data: str, split: str | None = "val", samples_per_clip: int = 1, clips: int | None = None,
                    steps: int | None = None, source_camera: str = "front", views=None, estimators=None,
                    progress: bool = False) -> dict:
    """Rows per clip, view, method and seed; means; the table (see the module docstring)."""
    from tqdm import tqdm

    from dataengine import open_dataset
    from world_model.diffusion.clip_checks import check_clip

    from .lpips_local import LocalLPIPS

    methods = Methods(run, steps, estimators)
    cfg = methods.cfg
    ds = open_dataset(data, split=split, modalities=["rgb", "depth", "normal", "valid"], num_frames=cfg["frames"],
                      resize=(cfg["height"], cfg["width"]), with_meta=True)
    todo = episodes(ds, source_camera, set(views or ()), clips)
    if not todo:
        raise InputError(f"{data}: no episode in split {split!r} has a {source_camera!r} camera and another camera"
                         + (f" among {', '.join(views)}" if views else "") + " (Table 3 renders into other cameras)")
    lpips, rows, kept, t0 = LocalLPIPS(), [], [], time.perf_counter()
    for src_item, view_items in tqdm(todo, unit="clip", desc="table 3", disable=not progress):
        for item in (src_item, *view_items.values()):   # finite, and no frames repeated to fill them
            check_clip(item, cfg["frames"], str(data))
        r, k = _clip_rows(methods, src_item, view_items, samples_per_clip, lpips)
        rows += r
        kept.append(k)
    summary = summarise(rows)
    return {"run": str(run), "checkpoint": methods.ckpt.name, "data": str(data), "split": split,
            "source_camera": source_camera, "samples_per_clip": samples_per_clip, "clips": len(kept),
            "seconds": round(time.perf_counter() - t0, 1), "splat_radius": RADIUS, "lpips": lpips.status,
            "estimators_only": methods.describe(), "rows": rows, "summary": summary, "table": markdown(summary),
            "_videos": kept}
