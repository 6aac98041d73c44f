"""The RGB-DN world model on this machine: step time and memory per preset, sampling time per
clip, and the `tiny` preset trained for a fixed wall-clock budget against copying the first frame
(the strongest simple baseline) on the pixels that move, on training clips and held-out clips, in
the same run. (Not named world_model.py: a script's folder comes first on sys.path, and that name
would shadow the `world_model` package for every benchmark here.)

    python benchmarks/rgbdn_world_model.py [--data data/world_model] [--minutes 20] [--max-steps N]
                                           [--clips 32] [--guidance 1 1] [--sample-steps 1 25] [--json out.json]

Training stops at --minutes of wall-clock or --max-steps optimizer steps, whichever comes first
(on a shared machine a step budget keeps runs comparable; both are printed). --guidance gives the
text and image CFG scales used for the model's samples (default: the preset objective's, none for
the CPU presets; 7.5 1.5 as released). Each --sample-steps value is scored; the first gives the
JSON's `quality` (1 step is the model's mean prediction, the posterior mean of the clip; more
steps draw a sample).

The data is a built dataset with train and val splits (default: recipes/world_model.yaml's, built
here if missing, ~15 min; its val split is unseen scenes; the quickstart: --data data/quickstart
--recipe recipes/quickstart.yaml). Training uses the train split only; "held-out" is the val split.

    python benchmarks/rgbdn_world_model.py --scaling [--data data/world_model] [--shares 12 96 600]
                                           [--preset tiny] [--perturb [FACTOR ...]] [--feed] [--json out.json]

--scaling trains the preset with the same budget (--minutes, --max-steps) on the first N training
episodes of the data for each N in --shares (default 1x, 8x and 50x the quickstart's 12 episodes;
the data defaults to recipes/world_model.yaml's, built if missing, whose val split is unseen
scenes), scores each on the same held-out clips (--clips, 32 by default here) against
copy-the-first-frame, prints a table and writes a plot (--plot, default beside --json). --perturb
scores the (largest) model on held-out scenes with one PyBullet randomisation factor beyond its
training range (perturb.py; all five factors when none is named), --perturb-episodes new scenes
each. --feed measures training throughput end to end (loader with --workers DataLoader workers +
batch preparation + step) against the step alone on the same batches. --profile profiles a step of
each of --presets. --train-config takes TrainConfig overrides as JSON (smaller models for tests,
other sizes); --threads sets torch's intra-op threads.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from dataengine.errors import DataEngineError, InputError
from world_model.common.curve_plot import curve_panel
from world_model.diffusion import moving_pixels as E
from world_model.diffusion.runs import load_pipeline
from world_model.diffusion.model import RGBDNTransformer, get_preset
from world_model.diffusion.sample import Guidance
from world_model.diffusion.train import TRAIN_PRESETS, TrainConfig, Trainer, train

ROOT = Path(__file__).resolve().parents[1]
QUICKSTART_EPISODES = 12
DEFAULT_SHARES = (12, 96, 600)          # 1x, 8x and 50x the quickstart's episodes
TRAIN_SHARD = re.compile(r"(?:^|/)train-(\d+)-\d+\.tar$")
METRIC_NAMES = {"psnr": "psnr", "abs_rel": "absrel", "normal_deg": "normal_mean_deg"}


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


def profile_step(preset: str, steps: int = 2, overrides: dict | None = None) -> dict:
    """Where a CPU training step's time goes (forward + backward + AdamW on step_timing's batch,
    one warm-up step): the step's time without the profiler, then torch.profiler's top operators by
    self CPU time, and the forward's split between the backbone and the DN head (forward hooks)."""
    from torch.profiler import ProfilerActivity, profile

    cfg = TRAIN_PRESETS[preset]
    m = get_preset(preset, **(overrides or {}))
    torch.manual_seed(0)
    model = RGBDNTransformer(m)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    x = torch.randn(cfg.batch_size, cfg.frames, 6 * m.latent_channels, cfg.height // 2, cfg.width // 2)
    text = torch.randn(cfg.batch_size, m.max_text_tokens, m.text_dim)
    t = torch.randint(0, 1000, (cfg.batch_size,))
    clocks = {name: ForwardClock(getattr(model, name)) for name in ("transformer", "dn_out_proj", "dn_out")}

    def step():
        loss = model(x, text, t).square().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    step()
    for c in clocks.values():
        c.seconds = 0.0
    t0 = time.perf_counter()
    for _ in range(steps):                  # unprofiled: the profiler's own cost is large on small ops
        step()
    total = (time.perf_counter() - t0) / steps
    forward = {k: round(c.seconds / steps, 3) for k, c in clocks.items()}
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(steps):
            step()
    ops = sorted(prof.key_averages(), key=lambda e: e.self_cpu_time_total, reverse=True)
    all_self = sum(e.self_cpu_time_total for e in ops) or 1
    params = sum(p.numel() for p in model.parameters())
    return {"preset": preset, "step_s": round(total, 3), "params_M": round(params / 1e6, 2),
            "shape": f"{cfg.batch_size}x{cfg.frames}x{cfg.height}x{cfg.width}",
            "forward_s": forward,
            "top_ops": [{"op": e.key, "share": round(e.self_cpu_time_total / all_self, 3),
                         "calls": e.count // steps} for e in ops[:10]]}


def print_profile(p: dict) -> None:
    f = p["forward_s"]
    print(f"\n{p['preset']}: {p['params_M']} M params, batch {p['shape']}, {p['step_s']} s per step (unprofiled); "
          f"forward: backbone {f['transformer']} s (its DN hook included), DN conv {f['dn_out_proj']} s, "
          f"DN MLP {f['dn_out']} s\n")
    print("| operator (self CPU) | share | calls per step |")
    print("|---|---|---|")
    for o in p["top_ops"]:
        print(f"| {o['op']} | {o['share']:.1%} | {o['calls']} |")


def _sync(dev: torch.device) -> None:
    if dev.type == "cuda":
        torch.cuda.synchronize(dev)


def evaluate(run: Path, data: str, split: str, clips: int, steps: int, guidance: Guidance | None) -> dict:
    """The run's predictions of `clips` clips of `split` against copying the first frame, on moving
    pixels. guidance None: the run's objective's default (schedule.Objective)."""
    from dataengine import open_dataset

    pipe = load_pipeline(run)
    guidance = guidance or pipe.schedule.default_guidance
    cfg = pipe.config
    ds = open_dataset(data, split=split, modalities=["rgb", "depth", "normal"], num_frames=cfg["frames"],
                      resize=(cfg["height"], cfg["width"]))
    rows, t_sample = [], []
    for i, item in enumerate(ds):
        if i >= clips:
            break
        mask = E.moving_mask(item)
        t0 = time.perf_counter()
        pred = pipe.predict_clip(item, seed=i, steps=steps, guidance=guidance)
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
    quality = {("heldout" if r["split"] == "val" else r["split"]): named(r) for r in results}
    presets = {r["preset"]: {"step_seconds": r["step_s"], "peak_rss_gb": r["peak_rss_GB"], **r} for r in timing}
    return {"presets": presets, "quality": quality, "training": trained, "evaluation": results}


def named(result: dict) -> dict:
    """{model, copy_first_frame} with the contract's metric names, from one evaluate() result."""
    return {who: {METRIC_NAMES[k]: v for k, v in result[who].items()} for who in ("model", "copy_first_frame")}


def ensure_data(path: Path, recipe: Path = ROOT / "recipes" / "quickstart.yaml") -> str:
    if (path / "manifest.json").is_file():
        return str(path)
    from dataengine.build import build
    from dataengine.recipe import load_recipe

    print(f"building {recipe.name} into {path} (once)", file=sys.stderr)
    build(load_recipe(recipe), path, progress=False)
    return str(path)


def train_config(preset: str, overrides: str | None) -> TrainConfig:
    """The preset's TrainConfig, with --train-config's JSON object of field overrides."""
    if preset not in TRAIN_PRESETS:
        raise InputError(f"--preset: unknown preset {preset!r}; known: {', '.join(TRAIN_PRESETS)}")
    if not overrides:
        return TRAIN_PRESETS[preset]
    try:
        fields = json.loads(overrides)
        if not isinstance(fields, dict):
            raise TypeError(f"expected a JSON object of TrainConfig fields, got {type(fields).__name__}")
        return dataclasses.replace(TRAIN_PRESETS[preset], **fields)
    except (ValueError, TypeError) as exc:
        raise InputError(f"--train-config: {exc}") from None


def train_for_budget(data: str, run: Path, cfg: TrainConfig, minutes: float, max_steps: int) -> dict:
    """Train until `minutes` of wall clock or `max_steps`, whichever comes first; both are returned."""
    t0 = time.perf_counter()
    rows = train(data, run, cfg, max_steps=max_steps, progress=False, max_seconds=minutes * 60)
    return {"steps": len(rows), "minutes": round((time.perf_counter() - t0) / 60, 2),
            "budget_minutes": minutes, "budget_steps": max_steps,
            "first_loss": round(rows[0]["loss"], 4),
            "last_loss": round(float(np.mean([r["loss"] for r in rows[-20:]])), 4)}


# -- data shares (--scaling) ---------------------------------------------------------------------
def _episodes(entry: dict, cameras: set[str]) -> set[str]:
    """Episode ids of a manifest shard entry (its keys are <episode id>_<camera>)."""
    out = set()
    for key in entry.get("keys") or ():
        out.add(next((key[: -len(c) - 1] for c in cameras if key.endswith("_" + c)), key))
    return out


def share_folder(data: Path, episodes: int, out: Path) -> dict:
    """A dataset folder of the first `episodes` training episodes of `data`: its first build tasks'
    train shards (hard links, or copies across file systems) under a manifest of their own."""
    from dataengine.manifest import read_manifest
    from dataengine.shards import atomic_write_bytes

    _, manifest = read_manifest(str(data))
    cameras = {c for src in manifest.get("sources", {}).values() for c in src.get("params", {}).get("cameras", [])}
    tasks: dict[int, list[dict]] = {}
    for entry in manifest["shards"]:
        m = TRAIN_SHARD.search(entry["path"])
        if m and entry.get("split") == "train":
            tasks.setdefault(int(m.group(1)), []).append(entry)
    kept, seen = [], set()
    for task in sorted(tasks):
        if len(seen) >= episodes:
            break
        kept += tasks[task]
        seen |= {e for entry in tasks[task] for e in _episodes(entry, cameras)}
    if len(seen) < episodes:
        raise InputError(f"{data}: its train split holds {len(seen)} episodes, fewer than the share of "
                         f"{episodes} asked for (--shares)")
    for entry in kept:
        _link(data / entry["path"], out / entry["path"])
    samples = sum(e["samples"] for e in kept)
    sub = {**manifest, "shards": kept, "splits": {"train": samples}, "subset_of": str(data),
           "totals": {**manifest["totals"], "samples": samples, "shards": len(kept), "episodes": len(seen),
                      "bytes": sum(e["bytes"] for e in kept)}}
    atomic_write_bytes(out / "manifest.json", json.dumps(sub, indent=1).encode())
    return {"episodes": len(seen), "clips": samples}


def _link(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)


def scaling(data: str, cfg: TrainConfig, args, guidance: Guidance, tmp: Path) -> tuple[list[dict], Path]:
    """One row per share: the same preset and budget, scored on the same held-out clips. Returns the
    rows and the largest share's run folder."""
    rows, run = [], None
    for n in args.shares:
        info = share_folder(Path(data), n, tmp / f"data_{n}")
        run = (args.runs or tmp) / f"run_{n}"
        trained = train_for_budget(str(tmp / f"data_{n}"), run, cfg, args.minutes, args.max_steps)
        held = [evaluate(run, data, "val", args.clips, steps, guidance) for steps in args.sample_steps]
        rows.append({"share": f"{info['episodes'] / QUICKSTART_EPISODES:.3g}x", "train_episodes": info["episodes"],
                     "train_clips": info["clips"], "training": trained, "heldout_clips": held[0]["clips"],
                     "sampling_steps": args.sample_steps[0], "quality": {"heldout": named(held[0])},
                     "by_sampling_steps": {str(h["sampling_steps"]): {"heldout": named(h),
                                                                      "sampling_s_per_clip": h["sampling_s_per_clip"]}
                                           for h in held}})
        print(f"share {rows[-1]['share']}: {info['episodes']} episodes, {trained['steps']} steps in "
              f"{trained['minutes']} min", file=sys.stderr)
    return rows, run


def print_scaling(rows: list[dict], cfg: TrainConfig) -> None:
    print(f"\n{cfg.preset} preset, {cfg.frames}x{cfg.height}x{cfg.width}, batch {cfg.batch_size}; held-out "
          "(unseen scenes), moving pixels; model / copy-the-first-frame\n")
    print("| share | train episodes | train clips | steps | minutes | sampling steps | PSNR (dB) | depth AbsRel "
          "| normal angle (deg) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        t = r["training"]
        for steps, by in r["by_sampling_steps"].items():
            q = by["heldout"]
            cell = lambda m, f: f"{q['model'][m]:{f}} / {q['copy_first_frame'][m]:{f}}"  # noqa: E731
            print(f"| {r['share']} | {r['train_episodes']} | {r['train_clips']} | {t['steps']} | {t['minutes']} | "
                  f"{steps} | {cell('psnr', '.2f')} | {cell('absrel', '.3f')} | {cell('normal_mean_deg', '.1f')} |")


def plot_scaling(rows: list[dict], path: Path) -> None:
    """Three panels (PSNR, AbsRel, normal angle) against training episodes (log scale): the model
    (blue) and copy-the-first-frame (grey), drawn with OpenCV (no plotting library needed)."""
    import cv2

    from dataengine.shards import atomic_write_bytes

    W, H, pad = 380, 300, 55
    img = np.full((H, 3 * W, 3), 255, np.uint8)
    xs = np.log10([max(r["train_episodes"], 1) for r in rows])
    panels = (("psnr", "PSNR dB (higher better)"), ("absrel", "depth AbsRel (lower better)"),
              ("normal_mean_deg", "normal deg (lower better)"))
    for k, (metric, title) in enumerate(panels):
        series = {who: np.array([r["quality"]["heldout"][who][metric] for r in rows], float)
                  for who in ("model", "copy_first_frame")}
        curve_panel(img[:, k * W:(k + 1) * W], xs, series, title, [r["train_episodes"] for r in rows], pad)
    ok, buf = cv2.imencode(".png", img)
    atomic_write_bytes(path, buf.tobytes())


# -- perturbed held-out scenes (--perturb) -------------------------------------------------------
PERTURB_SEED_OFFSET = 1_000_003        # the perturbed scenes' recipe seed: scenes no training clip shows


def perturbed_recipe(recipe: Path, factor: str | None, episodes: int):
    """The recipe's PyBullet sources with `factor` beyond its training range (None: as trained), on
    `episodes` new scenes each, all held out (split val)."""
    from dataengine.recipe import load_recipe, parse_recipe

    data = load_recipe(recipe).model_dump(mode="json")
    sources = [s for s in data["sources"] if s["type"] == "pybullet"]
    if not sources:
        raise InputError(f"{recipe}: --perturb needs a recipe with a pybullet source")
    for s in sources:
        s["episodes"] = episodes
        if factor is not None:
            s["params"]["perturb"] = factor
    data.update(name=f"{data['name']}_perturb_{factor or 'none'}", seed=data["seed"] + PERTURB_SEED_OFFSET,
                sources=sources, annotators=[], splits={"val": 1.0})
    return parse_recipe(data, f"{recipe} (perturb {factor or 'none'})")


def perturbed_quality(run: Path, args, guidance: Guidance) -> dict:
    """Held-out quality per perturbation factor ("none": new scenes within the training ranges)."""
    from dataengine.build import build

    out = {}
    for factor in [None, *args.perturb]:
        name = factor or "none"
        folder = args.perturb_data / name
        if not (folder / "manifest.json").is_file():
            build(perturbed_recipe(args.recipe, factor, args.perturb_episodes), folder, progress=False)
        res = evaluate(run, str(folder), "val", args.clips, args.sample_steps[0], guidance)
        out[name] = {**named(res), "clips": res["clips"]}
    return out


def print_perturbed(per: dict) -> None:
    print("\nheld-out scenes per perturbed factor (moving pixels; model / copy-the-first-frame)\n")
    print("| factor | clips | PSNR (dB) | depth AbsRel | normal angle (deg) |")
    print("|---|---|---|---|---|")
    for name, q in per.items():
        cell = lambda m, f: f"{q['model'][m]:{f}} / {q['copy_first_frame'][m]:{f}}"  # noqa: E731
        print(f"| {name} | {q['clips']} | {cell('psnr', '.2f')} | {cell('absrel', '.3f')} | "
              f"{cell('normal_mean_deg', '.1f')} |")


# -- the loader keeps the model fed (--feed) -----------------------------------------------------
class ForwardClock:
    """Seconds spent inside a module's forward (hooks around it), summed over calls."""

    def __init__(self, module: torch.nn.Module):
        self.seconds, self._t0 = 0.0, 0.0
        module.register_forward_pre_hook(lambda *_: setattr(self, "_t0", time.perf_counter()))
        module.register_forward_hook(lambda *_: self._stop())

    def _stop(self) -> None:
        self.seconds += time.perf_counter() - self._t0


class TimedCall:
    """A callable (the text encoder) that sums the seconds spent in its calls."""

    def __init__(self, fn):
        self.fn, self.seconds = fn, 0.0

    def __call__(self, *a, **k):
        t0 = time.perf_counter()
        try:
            return self.fn(*a, **k)
        finally:
            self.seconds += time.perf_counter() - t0


def feed_rate(data: str, cfg: TrainConfig, workers: int, steps: int, tmp: Path) -> dict:
    """samples/s of `steps` training steps end to end (loader + batch preparation + step) and of the
    model's step alone in the same steps, on the same batches: its forward (timed by hooks) and
    Trainer.update (backward, clipping, AdamW, EMA); and where the rest goes per step (waiting for
    the loader, the text encoder, other batch preparation). One warm-up step first (workers start)."""
    trainer = Trainer(data, tmp / f"feed_{workers}", dataclasses.replace(cfg, workers=workers), device="cpu")
    it = trainer.batches()               # world-model train's own loader, with --workers `workers`
    loss, _, _ = trainer.loss(next(it))
    trainer.update(loss)
    clock, trainer.text = ForwardClock(trainer.model), TimedCall(trainer.text)
    waits = {"loader": 0.0, "update": 0.0}
    t0 = time.perf_counter()
    for _ in range(steps):
        t1 = time.perf_counter()
        batch = next(it)
        t2 = time.perf_counter()
        loss, _, _ = trainer.loss(batch)
        t3 = time.perf_counter()
        trainer.update(loss)
        waits["loader"] += t2 - t1
        waits["update"] += time.perf_counter() - t3
    end_to_end, alone = time.perf_counter() - t0, clock.seconds + waits["update"]
    n, per_step = steps * cfg.batch_size, lambda x: round(x / steps, 4)  # noqa: E731
    return {"workers": workers, "steps": steps, "batch": cfg.batch_size,
            "end_to_end_samples_per_s": round(n / end_to_end, 3), "model_only_samples_per_s": round(n / alone, 3),
            "ratio": round(alone / end_to_end, 3), "step_s": per_step(alone),
            "loader_wait_s": per_step(waits["loader"]), "text_s": per_step(trainer.text.seconds),
            "other_prep_s": per_step(end_to_end - alone - waits["loader"] - trainer.text.seconds),
            "torch_threads": torch.get_num_threads()}


def print_feed(rows: list[dict], cfg: TrainConfig) -> None:
    print(f"\ntraining throughput, {cfg.preset} preset ({cfg.frames}x{cfg.height}x{cfg.width}, batch "
          f"{cfg.batch_size}), same batches; seconds per step\n")
    print("| DataLoader workers | steps | end to end (samples/s) | step alone (samples/s) | end to end / alone "
          "| step | loader wait | text encoder | other prep |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['workers']} | {r['steps']} | {r['end_to_end_samples_per_s']} | "
              f"{r['model_only_samples_per_s']} | {r['ratio']:.2f} | {r['step_s']} | {r['loader_wait_s']} | "
              f"{r['text_s']} | {r['other_prep_s']} |")


# -- command line --------------------------------------------------------------------------------
def parse_args(argv=None) -> argparse.Namespace:
    from dataengine.sources.pybullet.perturb import FACTORS

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, help="a built dataset (default: data/world_model), built from --recipe "
                    "if missing")
    ap.add_argument("--recipe", type=Path, help="the data's recipe (default: recipes/world_model.yaml)")
    ap.add_argument("--minutes", type=float, default=20.0, help="training wall-clock budget (per share)")
    ap.add_argument("--clips", type=int, help="clips evaluated per split (default 8; 32 with --scaling)")
    ap.add_argument("--max-steps", type=int, default=10**9, help="training step budget (per share)")
    ap.add_argument("--guidance", type=float, nargs=2, metavar=("TEXT", "IMAGE"),
                    help="CFG scales (default: the preset objective's; the CPU presets': 1 1, none)")
    ap.add_argument("--sample-steps", type=int, nargs="+", default=[1, 25],
                    help="sampling steps (--scaling: each is scored; the first is the table's and the JSON's "
                    "quality; 1 step is the model's mean prediction, the posterior mean of the clean clip)")
    ap.add_argument("--presets", nargs="*", default=["tiny", "small"],
                    help="presets to time (paper: 5B parameters, a GPU with ~80 GB; not a CPU preset)")
    ap.add_argument("--device", default="cpu", help="where the step timing runs (cuda for the paper preset)")
    ap.add_argument("--skip-quality", action="store_true",
                    help="no training for quality: step timing (e.g. on a GPU machine) and --feed only")
    ap.add_argument("--profile", action="store_true", help="profile a training step of each of --presets")
    ap.add_argument("--preset", default="tiny", help="the preset trained for quality (and --scaling, --feed)")
    ap.add_argument("--train-config", help="JSON object of TrainConfig overrides, e.g. '{\"batch_size\": 2}'")
    ap.add_argument("--scaling", action="store_true", help="train on growing shares of the data (--shares)")
    ap.add_argument("--shares", type=int, nargs="+", default=list(DEFAULT_SHARES),
                    help="training episodes per share (default: 1x, 8x, 50x the quickstart's 12)")
    ap.add_argument("--runs", type=Path, help="keep the run folder here (<preset>; --scaling: run_<episodes>; default: "
                    "a temporary folder, removed)")
    ap.add_argument("--plot", type=Path, help="the scaling plot (default: beside --json, .png)")
    ap.add_argument("--perturb", nargs="*", choices=sorted(FACTORS), metavar="FACTOR",
                    help=f"score held-out scenes per perturbed factor ({', '.join(FACTORS)}; all if none named)")
    ap.add_argument("--perturb-episodes", type=int, default=13, help="new scenes per perturbed factor")
    ap.add_argument("--perturb-data", type=Path, help="where the perturbed sets are built (kept)")
    ap.add_argument("--feed", action="store_true", help="training throughput: end to end against the step alone")
    ap.add_argument("--workers", type=int, nargs="+", default=[0, 1],
                    help="DataLoader workers for --feed (1: world-model train's default; 0: none)")
    ap.add_argument("--feed-steps", type=int, default=20)
    ap.add_argument("--threads", type=int, help="torch intra-op threads (default: torch's; 1 suits `tiny` on a "
                    "shared 2-core machine, docs/design/cpu_presets.md)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    if args.threads is not None:
        if args.threads < 1:
            ap.error("--threads must be at least 1")
        torch.set_num_threads(args.threads)
    default = "world_model"     # unseen scenes held out (the quickstart's 12 episodes: --data/--recipe)
    args.clips = args.clips if args.clips is not None else 32
    args.data = args.data or ROOT / "data" / default
    args.recipe = args.recipe or ROOT / "recipes" / f"{default}.yaml"
    if args.perturb is not None:
        args.perturb = args.perturb or list(FACTORS)
        args.perturb_data = args.perturb_data or args.data.parent / f"{args.data.name}_perturbed"
    if args.plot is None and args.json is not None:
        args.plot = args.json.with_suffix(".png")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    from world_model.outputs_guard import exit_on_bad_json_output

    exit_on_bad_json_output(args.json)   # before the work: never replaces a dataset's or run's file
    try:
        out = run_scaling(args) if args.scaling else run_default(args)
    except DataEngineError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return getattr(exc, "exit_code", 2)
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


def run_scaling(args) -> dict:
    cfg, guidance = train_config(args.preset, args.train_config), (Guidance(*args.guidance) if args.guidance else None)
    taken = [str(args.runs / f"run_{n}") for n in args.shares if args.runs and (args.runs / f"run_{n}").exists()]
    if taken:
        raise InputError(f"--runs: {', '.join(taken)} already exist: give a new folder")
    data = ensure_data(args.data, args.recipe)
    out: dict = {}
    with tempfile.TemporaryDirectory(prefix="wm_scaling_") as tmp:
        rows, run = scaling(data, cfg, args, guidance, Path(tmp))
        out["quality"] = dict(rows[-1]["quality"])
        if args.perturb is not None:
            out["quality"]["perturbed"] = perturbed_quality(run, args, guidance)
        if args.feed:
            out["feed"] = [feed_rate(data, cfg, w, args.feed_steps, Path(tmp)) for w in args.workers]
    print_scaling(rows, cfg)
    if args.perturb is not None:
        print_perturbed(out["quality"]["perturbed"])
    if args.feed:
        print_feed(out["feed"], cfg)
    out["scaling"] = {"preset": cfg.preset, "train_config": dataclasses.asdict(cfg), "data": data,
                      "budget": {"minutes": args.minutes, "max_steps": args.max_steps},
                      "torch_threads": torch.get_num_threads(), "rows": rows}
    if args.plot:
        plot_scaling(rows, args.plot)
        out["scaling"]["plot"] = str(args.plot)
        print(f"\nplot: {args.plot}")
    return out


def run_default(args) -> dict:
    if args.profile:
        profiles = [profile_step(p) for p in args.presets]
        for p in profiles:
            print_profile(p)
        return {"profiles": profiles}
    timing = [step_timing(p, device=args.device) for p in args.presets]
    print("| preset | params (M) | batch x frames x size | device, precision | step (s) | clips/s | "
          "peak RSS (GB) | peak GPU (GB) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in timing:
        print(f"| {r['preset']} | {r['params_M']} | {r['batch']} x {r['frames']} x {r['size']} | "
              f"{r['device']}, {r['precision']} | {r['step_s']} | {r['clips_per_s']} | {r['peak_rss_GB']} | "
              f"{r['peak_gpu_GB'] if r['peak_gpu_GB'] is not None else '-'} |")
    cfg, guidance = train_config(args.preset, args.train_config), (Guidance(*args.guidance) if args.guidance else None)
    if args.skip_quality:
        out = {"presets": to_json(timing, {}, [])["presets"]}
        if args.feed:
            with tempfile.TemporaryDirectory() as tmp:
                out["feed"] = [feed_rate(ensure_data(args.data, args.recipe), cfg, w, args.feed_steps, Path(tmp))
                               for w in args.workers]
            print_feed(out["feed"], cfg)
        return out
    if args.runs and (args.runs / cfg.preset).exists():
        raise InputError(f"--runs: {args.runs / cfg.preset} already exists: give a new folder")
    data = ensure_data(args.data, args.recipe)
    with tempfile.TemporaryDirectory() as tmp:
        run = (args.runs or Path(tmp)) / cfg.preset
        trained = train_for_budget(data, run, cfg, args.minutes, args.max_steps)
        results = [evaluate(run, data, split, args.clips, steps, guidance)
                   for split in ("train", "val") for steps in args.sample_steps]
        per = perturbed_quality(run, args, guidance) if args.perturb is not None else None
        feed = [feed_rate(data, cfg, w, args.feed_steps, Path(tmp)) for w in args.workers] if args.feed else None
    print(f"\n{cfg.preset} preset trained {trained['steps']} steps in {trained['minutes']} min "
          f"(loss {trained['first_loss']} -> {trained['last_loss']}, mean of the last 20); samples: "
          f"DDIM, guidance text {results[0]['guidance'][0]} image {results[0]['guidance'][1]}; quality: "
          f"{args.sample_steps[0]} sampling steps\n")
    print("| split | clips | who | sampling steps | PSNR moving px (dB) | depth AbsRel moving px "
          "| normal mean angle (deg) | sampling s/clip |")
    print("|---|---|---|---|---|---|---|---|")
    for r in results:
        for who in ("model", "copy_first_frame"):
            s = r[who]
            print(f"| {r['split']} | {r['clips']} | {who} | {r['sampling_steps']} | {s['psnr']:.2f} | "
                  f"{s['abs_rel']:.4f} | {s['normal_deg']:.2f} | "
                  f"{r['sampling_s_per_clip'] if who == 'model' else '-'} |")
    out = to_json(timing, trained, [r for r in results if r["sampling_steps"] == args.sample_steps[0]])
    out["evaluation"] = results
    if per is not None:
        out["quality"]["perturbed"] = per
        print_perturbed(per)
    if feed is not None:
        out["feed"] = feed
        print_feed(feed, cfg)
    return out


if __name__ == "__main__":
    sys.exit(main())
