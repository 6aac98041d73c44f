"""The RGB-DN world model on this machine: step time and memory per preset, sampling time per
clip, and the `tiny` preset trained for a fixed wall-clock budget against copying the first frame
(the strongest simple baseline) on the pixels that move, on training clips and held-out clips, in
the same run. (Not named world_model.py: a script's folder comes first on sys.path, and that name
would shadow the `world_model` package for every benchmark here.)

    python benchmarks/rgbdn_world_model.py [--data data/quickstart] [--minutes 10] [--max-steps N]
                                           [--clips 8] [--guidance 1 1] [--sample-steps 25] [--json out.json]

Training stops at --minutes of wall-clock or --max-steps optimizer steps, whichever comes first
(on a shared machine a step budget keeps runs comparable; both are printed). --guidance gives the
text and image CFG scales used for the model's samples (7.5 1.5 as released; 1 1 turns it off).

The data is a built dataset (default: the quickstart recipe, built here if missing) with train and
val splits. Training uses the train split only; "held-out" is the val split.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from world_model.diffusion import evaluate as E
from world_model.diffusion.generate import load_run
from world_model.diffusion.model import RGBDNTransformer, get_preset
from world_model.diffusion.sample import Guidance
from world_model.diffusion.train import TRAIN_PRESETS, train

ROOT = Path(__file__).resolve().parents[1]


def step_timing(preset: str, steps: int = 3, device: str = "cpu") -> dict:
    """Forward + backward + AdamW on a batch of the preset's shape (random latents), with the
    preset's precision (bf16 autocast) and gradient checkpointing, on `device`. Latent size: the
    pixel codec's (H/2, W/2, every frame) for the CPU presets, the CogVideoX VAE's (H/8, W/8,
    (frames - 1) / 4 + 1) for the paper preset."""
    cfg = TRAIN_PRESETS[preset]
    m = get_preset(preset)
    torch.manual_seed(0)
    dev = torch.device(device)
    model = RGBDNTransformer(m).to(dev)
    if cfg.grad_checkpointing:
        model.transformer.enable_gradient_checkpointing()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    vae = preset == "paper"
    F = (cfg.frames - 1) // 4 + 1 if vae else cfg.frames
    h, w = (cfg.height // 8, cfg.width // 8) if vae else (cfg.height // 2, cfg.width // 2)
    x = torch.randn(cfg.batch_size, F, 6 * m.latent_channels, h, w, device=dev)
    text = torch.randn(cfg.batch_size, m.max_text_tokens, m.text_dim, device=dev)
    t = torch.randint(0, 1000, (cfg.batch_size,), device=dev)
    times = []
    for i in range(steps + 1):
        _sync(dev)
        t0 = time.perf_counter()
        with torch.autocast(dev.type, dtype=torch.bfloat16, enabled=cfg.precision == "bf16"):
            out = model(x, text, t)
        loss = out.float().square().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        _sync(dev)
        if i:                                   # the first step pays one-off allocations
            times.append(time.perf_counter() - t0)
    return {"preset": preset, "params_M": round(sum(p.numel() for p in model.parameters()) / 1e6, 2),
            "batch": cfg.batch_size, "frames": F, "size": f"{cfg.height}x{cfg.width}",
            "step_s": round(float(np.median(times)), 3),
            "clips_per_s": round(cfg.batch_size / float(np.median(times)), 2),
            "peak_rss_GB": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2),
            "device": str(dev), "precision": cfg.precision, "grad_checkpointing": cfg.grad_checkpointing,
            "peak_gpu_GB": round(torch.cuda.max_memory_allocated(dev) / 2**30, 2) if dev.type == "cuda" else None}


def _sync(dev: torch.device) -> None:
    if dev.type == "cuda":
        torch.cuda.synchronize(dev)


def evaluate(run: Path, data: str, split: str, clips: int, steps: int, guidance: Guidance) -> dict:
    from dataengine import open_dataset

    model, schedule, codec, text, cfg, _ = load_run(run)
    ds = open_dataset(data, split=split, modalities=["rgb", "depth", "normal"], num_frames=cfg["frames"],
                      resize=(cfg["height"], cfg["width"]))
    rows, t_sample = [], []
    for i, item in enumerate(ds):
        if i >= clips:
            break
        mask = E.moving_mask(item)
        t0 = time.perf_counter()
        pred = E.predict(model, schedule, codec, text, item, seed=i, steps=steps, guidance=guidance)
        t_sample.append(time.perf_counter() - t0)
        rows.append({"key": item["key"], "model": E.score(pred, item, mask),
                     "copy_first_frame": E.score(E.copy_first_frame(item), item, mask)})
    mean = lambda who, m: float(np.nanmean([r[who][m] for r in rows])) if rows else float("nan")  # noqa: E731
    summary = {who: {m: round(mean(who, m), 4) for m in ("psnr", "abs_rel", "normal_deg")}
               for who in ("model", "copy_first_frame")}
    return {"split": split, "clips": len(rows), "sampling_s_per_clip": round(float(np.mean(t_sample)), 2),
            "sampling_steps": steps, "guidance": [guidance.text, guidance.image], **summary, "per_clip": rows}


def to_json(timing: list[dict], trained: dict, results: list[dict]) -> dict:
    """The layout of ../shared/notes/contracts.md ("presets", "quality" with `psnr`, `absrel`,
    `normal_mean_deg` per method and split), plus the per-clip rows and the training record."""
    names = {"psnr": "psnr", "abs_rel": "absrel", "normal_deg": "normal_mean_deg"}
    quality = {("heldout" if r["split"] == "val" else r["split"]): {
        who: {names[k]: v for k, v in r[who].items()} for who in ("model", "copy_first_frame")}
        for r in results}
    presets = {r["preset"]: {"step_seconds": r["step_s"], "peak_rss_gb": r["peak_rss_GB"], **r} for r in timing}
    return {"presets": presets, "quality": quality, "training": trained, "evaluation": results}


def ensure_data(path: Path) -> str:
    if (path / "manifest.json").is_file():
        return str(path)
    from dataengine.build import build
    from dataengine.recipe import load_recipe

    build(load_recipe(ROOT / "recipes" / "quickstart.yaml"), path, progress=False)
    return str(path)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=ROOT / "data" / "quickstart")
    ap.add_argument("--minutes", type=float, default=10.0, help="training wall-clock budget")
    ap.add_argument("--clips", type=int, default=8, help="clips evaluated per split")
    ap.add_argument("--max-steps", type=int, default=10**9, help="training step budget")
    ap.add_argument("--guidance", type=float, nargs=2, default=[7.5, 1.5], metavar=("TEXT", "IMAGE"))
    ap.add_argument("--sample-steps", type=int, default=25)
    ap.add_argument("--presets", nargs="+", default=["tiny", "small"],
                    help="presets to time (paper: 5B parameters, a GPU with ~80 GB; not a CPU preset)")
    ap.add_argument("--device", default="cpu", help="where the step timing runs (cuda for the paper preset)")
    ap.add_argument("--skip-quality", action="store_true", help="step timing only (e.g. on a GPU machine)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    from world_model.outputs_guard import exit_on_bad_json_output

    exit_on_bad_json_output(args.json)   # before the work: never replaces a dataset's or run's file
    timing = [step_timing(p, device=args.device) for p in args.presets]
    print("| preset | params (M) | batch x frames x size | device, precision | step (s) | clips/s | "
          "peak RSS (GB) | peak GPU (GB) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in timing:
        print(f"| {r['preset']} | {r['params_M']} | {r['batch']} x {r['frames']} x {r['size']} | "
              f"{r['device']}, {r['precision']} | {r['step_s']} | {r['clips_per_s']} | {r['peak_rss_GB']} | "
              f"{r['peak_gpu_GB'] if r['peak_gpu_GB'] is not None else '-'} |")
    if args.skip_quality:
        if args.json:
            args.json.write_text(json.dumps({"presets": to_json(timing, {}, [])["presets"]}, indent=1))
        return 0
    data = ensure_data(args.data)
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "tiny"
        t0 = time.perf_counter()
        rows = train(data, run, TRAIN_PRESETS["tiny"], max_steps=args.max_steps, progress=False,
                     max_seconds=args.minutes * 60)
        trained = {"steps": len(rows), "minutes": round((time.perf_counter() - t0) / 60, 2),
                   "first_loss": round(rows[0]["loss"], 4), "last_loss": round(float(np.mean(
                       [r["loss"] for r in rows[-20:]])), 4)}
        guidance = Guidance(*args.guidance)
        results = [evaluate(run, data, split, args.clips, args.sample_steps, guidance) for split in ("train", "val")]
    print(f"\ntiny preset trained {trained['steps']} steps in {trained['minutes']} min "
          f"(loss {trained['first_loss']} -> {trained['last_loss']}, mean of the last 20); samples: "
          f"{args.sample_steps} DDIM steps, guidance text {args.guidance[0]} image {args.guidance[1]}\n")
    print("| split | clips | who | PSNR moving px (dB) | depth AbsRel moving px | normal mean angle (deg) "
          "| sampling s/clip |")
    print("|---|---|---|---|---|---|---|")
    for r in results:
        for who in ("model", "copy_first_frame"):
            s = r[who]
            print(f"| {r['split']} | {r['clips']} | {who} | {s['psnr']:.2f} | {s['abs_rel']:.4f} | "
                  f"{s['normal_deg']:.2f} | {r['sampling_s_per_clip'] if who == 'model' else '-'} |")
    if args.json:
        args.json.write_text(json.dumps(to_json(timing, trained, results), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
