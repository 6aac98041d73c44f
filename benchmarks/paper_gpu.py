"""The paper preset on one GPU: a training step at 49 x 480 x 640 (13 x 60 x 80 latents, bf16,
gradient checkpointing) and 50-step sampling of one clip as released (CogVideoX's DPM steps, text
CFG 7.5 and image CFG 1.5: three transformer passes per step); seconds and peak GPU memory.

    python benchmarks/paper_gpu.py --json out/paper_gpu.json            # a GPU (cuda)
    python benchmarks/paper_gpu.py --tiny --json out/paper_gpu_tiny.json # the same code, tiny, on CPU

The model is the paper preset built on the device with random weights (the time and memory do not
depend on the values; --weights-dir DIR loads a released folder's transformer instead). Latents
and T5 tokens are random of the real sizes: the VAE and the text encoder are not timed (the
release encodes once per clip; the training caches latents). `--params bf16` (default) trains
bf16 weights with AdamW state in bf16, as the release does (it loads CogVideoX-5b-I2V in bf16 and
casts nothing back); `--params fp32` is world_model/diffusion/train.py's (fp32 weights and AdamW
state, the forward under bf16 autocast): about 91 GB of states alone at 5.7 B parameters, more
than an 80 GB card holds, which is why the paper preset trains with FSDP. Sampling runs in bf16
either way (the release's inference dtype). Results page: docs/results/paper_gpu.md.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import time
from pathlib import Path

import torch

from world_model.diffusion import batches
from world_model.diffusion.cpu_bf16 import step_context
from world_model.diffusion.model import RGBDNTransformer, get_preset
from world_model.diffusion.sample import Guidance, sample
from world_model.diffusion.schedule import Schedule

TINY = dict(layers=2, heads=2, head_dim=32, text_dim=32, max_text_tokens=16, time_embed_dim=32)
PAPER_LATENTS = (13, 60, 80)         # 49 frames of 480 x 640 through the CogVideoX VAE
TINY_LATENTS = (3, 8, 10)


def build(args, device: torch.device):
    cfg = get_preset("paper", **(TINY if args.tiny else {}))
    if args.weights_dir:
        from world_model.diffusion.released import load_released

        model = load_released(args.weights_dir).to(device)
    else:
        torch.manual_seed(0)
        with device:                   # initialised on the device: no 23 GB host copy
            model = RGBDNTransformer(cfg)
    dtype = torch.bfloat16 if args.params == "bf16" else torch.float32
    return model.to(dtype), model.cfg


def inputs(cfg, latents, device, dtype, gen):
    F, h, w = latents
    C = cfg.latent_channels
    z = torch.randn(1, F, 3 * C, h, w, generator=gen)
    text = torch.randn(1, cfg.max_text_tokens, cfg.text_dim, generator=gen)
    return z.to(device, dtype), text.to(device, dtype)


def train_steps(model, cfg, latents, args, device) -> dict:
    """Forward (bf16 autocast), v-prediction loss, backward with gradient checkpointing, clip 1.0,
    AdamW (the paper preset's lr and betas) per step; the first step is a warm-up, not counted."""
    dtype = next(model.parameters()).dtype
    schedule, gen = Schedule("release"), torch.Generator().manual_seed(0)
    sched = schedule.scheduler("ddpm")
    model.train().transformer.enable_gradient_checkpointing()
    opt = torch.optim.AdamW(model.parameters(), lr=5e-5, betas=(0.9, 0.95), weight_decay=1e-3)
    seconds = []
    reset_peak(device)
    for _ in range(args.train_steps + 1):
        z, text = inputs(cfg, latents, device, dtype, gen)
        noise, t = torch.randn_like(z), torch.randint(0, 1000, (1,), generator=gen).to(device)
        cond = torch.zeros_like(z)
        cond[:, :1] = z[:, :1]
        t0 = synced(device)
        with step_context(device, "bf16"):     # CPU: without oneDNN (cpu_bf16.py)
            with torch.autocast(device.type, dtype=torch.bfloat16):
                pred = model(batches.model_input(schedule.noisy(sched, z, noise, t), cond), text, t)
            loss = (pred.float() - schedule.target(sched, z, noise, t).float()).square().mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        seconds.append(synced(device) - t0)
    del opt
    model.zero_grad(set_to_none=True)
    return {"seconds_median": statistics.median(seconds[1:]), "seconds": seconds[1:],
            "params": args.params, "gradient_checkpointing": True, **peak(device)}


def sample_clip(model, cfg, latents, args, device) -> dict:
    """One clip, as released: bf16, DPM steps, text 7.5 / image 1.5 guidance, first frame unguided."""
    model = model.to(torch.bfloat16).eval()
    gen = torch.Generator().manual_seed(1)
    z, text = inputs(cfg, latents, device, torch.bfloat16, gen)
    uncond = torch.randn(text.shape, generator=gen).to(device, torch.bfloat16)   # the empty prompt's T5 tokens
    reset_peak(device)
    t0 = synced(device)
    out = sample(model, Schedule("release"), z[:, :1], latents[0], text, seed=0, steps=args.steps,
                 guidance=Guidance(7.5, 1.5), uncond_text=uncond)
    seconds = synced(device) - t0
    return {"seconds_per_clip": seconds, "steps": args.steps, "passes_per_step": 3,
            "finite": bool(torch.isfinite(out).all()), **peak(device)}


def synced(device: torch.device) -> float:
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return time.perf_counter()


def reset_peak(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.empty_cache()
        torch.cuda.reset_peak_memory_stats(device)


def peak(device: torch.device) -> dict:
    if device.type == "cuda":
        return {"peak_gpu_gb": torch.cuda.max_memory_allocated(device) / 2**30}
    return {"peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20}   # process lifetime


def run(args) -> dict:
    device = torch.device(args.device or ("cuda" if torch.cuda.is_available() else "cpu"))
    latents = TINY_LATENTS if args.tiny else PAPER_LATENTS
    model, cfg = build(args, device)
    result = {"device": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu",
              "preset": "paper" + (" (tiny)" if args.tiny else ""), "latents": list(latents),
              "parameters": sum(p.numel() for p in model.parameters())}
    for name, fn in (("train_step", train_steps), ("sampling", sample_clip)):
        try:
            result[name] = fn(model, cfg, latents, args, device)
        except torch.cuda.OutOfMemoryError as exc:      # a figure in itself: say so, keep the other
            result[name] = {"out_of_memory": str(exc).splitlines()[0], **peak(device)}
            model.zero_grad(set_to_none=True)
    return result


def table(result: dict) -> str:
    rows = ["| what | seconds | peak memory (GB) |", "|---|---|---|"]
    for name, key in (("train_step", "seconds_median"), ("sampling", "seconds_per_clip")):
        r = result[name]
        mem = r.get("peak_gpu_gb", r.get("peak_rss_gb"))
        seconds = f"{r[key]:.3f}" if key in r else "out of memory"
        rows.append(f"| {name} | {seconds} | {mem:.2f} |")
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tiny", action="store_true", help="a 2-layer paper-shaped model on tiny latents (CPU smoke)")
    ap.add_argument("--device", help="default: cuda when available, else cpu")
    ap.add_argument("--params", choices=["bf16", "fp32"], default="bf16", help="training weights/optimizer dtype")
    ap.add_argument("--train-steps", type=int, default=3, help="timed training steps (after one warm-up)")
    ap.add_argument("--steps", type=int, default=50, help="sampling steps")
    ap.add_argument("--weights-dir", type=Path, help="a released TesserAct transformer folder to load")
    ap.add_argument("--json", type=Path, help="write the figures here")
    args = ap.parse_args(argv)
    result = run(args)
    print(table(result))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
