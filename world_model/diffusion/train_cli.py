"""`world-model train DATA --preset P --out RUN --max-steps N [--resume]`: the CLI of train.py
(world_model/cli.py dispatches here). Usage is checked before any model or data is touched."""

from __future__ import annotations

from pathlib import Path

from dataengine.api import InputError

from . import batches
from .distributed import PARALLEL
from .presets import PRESETS
from .train import train


def _size(text: str) -> tuple[int, int, int]:
    parts = text.lower().split("x")
    if len(parts) != 3 or not all(p.isdigit() and 0 < int(p) <= 4096 for p in parts):
        raise InputError(f"--sizes {text!r}: expected HxWxFRAMES, e.g. 32x32x9")
    return int(parts[0]), int(parts[1]), int(parts[2])


def add_arguments(p) -> None:
    p.add_argument("data", nargs="+", help="dataset folder(s), manifest(s) or shard(s): their train "
                   "splits; several are mixed (--weights)")
    p.add_argument("--weights", type=float, nargs="+", help="sampling rate per dataset (default: equal)")
    p.add_argument("--sizes", nargs="+", help="HxWxFRAMES per dataset (default: the preset's), e.g. "
                   "32x32x9 48x64x5; batches hold clips of one size")
    p.add_argument("--preset", default="tiny", choices=sorted(PRESETS), help="model, run and codec preset "
                   "(presets.py)")
    p.add_argument("--out", required=True, type=Path, help="run folder (config, checkpoints, metrics)")
    p.add_argument("--max-steps", type=int, required=True, help="stop after N optimizer steps in all")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--batch-size", type=int, help="clips per step (default: the preset's)")
    p.add_argument("--seed", type=int, help="run seed (default 0)")
    p.add_argument("--rrd", type=Path, help="also log loss curves to this rerun .rrd recording")
    p.add_argument("--vae", help="a local AutoencoderKLCogVideoX folder (latents for full-size presets)")
    p.add_argument("--t5", help="a local T5 encoder folder (text for the paper preset)")
    p.add_argument("--modalities", nargs="+", choices=batches.MODALITIES,
                   help="what the model learns (default all three; `rgb`: the RGB-only twin that Table 2's "
                   "post-hoc estimation baseline uses)")
    p.add_argument("--keyframes", type=int, nargs="?", const=13, metavar="N",
                   help="a keyframe world model: each clip is the episode's first frame plus its keyframes, "
                   "fitted to N frames (default 13, the paper's maximum; longer episodes evenly subsampled "
                   "keeping the first and last, shorter ones end on their last keyframe repeated)")
    p.add_argument("--device", default="auto", help="auto (CUDA when torch sees one; cuda:LOCAL_RANK under "
                   "torchrun), cpu, cuda, cuda:1 (not part of the run's identity: resume anywhere)")
    p.add_argument("--parallel", choices=PARALLEL, help="under torchrun: ddp (default) or fsdp (sharded "
                   "weights, gradients and optimizer state; the paper preset's default)")
    p.add_argument("--codec-factor", type=int, metavar="F", help="pixel-unshuffle factor of the latents "
                   "(default: the preset's; the model's latent channels and grid follow)")
    p.add_argument("--codec-folder", type=Path, metavar="DIR", help="a small VAE from `world-model train-codec` "
                   "in place of the preset's pixel unshuffle (the model's latent channels and grid follow)")
    p.add_argument("--patch", type=int, help="the transformer's patch side in latents (default: the preset's)")
    p.add_argument("--depth-curve", type=float, metavar="K", help="bend depth before the latents: 0 linear "
                   "(released), 9 inverse depth for a 10x depth range (codec.py; default: the preset's)")
    p.add_argument("--workers", type=int, default=1, help="DataLoader worker processes decoding clips "
                   "beside the training process (default 1: measured to keep `tiny` fed on 2 cores; "
                   "not part of the run's identity)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _codec_overrides(cfg, args) -> dict:
    """TrainConfig.codec and .model from --codec-factor, --patch and --depth-curve."""
    codec, model = {}, {}
    if args.codec_folder is not None:
        if args.codec_factor is not None or args.depth_curve is not None:
            raise InputError("--codec-folder replaces the pixel-unshuffle codec: no --codec-factor or --depth-curve")
        from .small_vae import SmallVAE

        vae = SmallVAE(args.codec_folder)
        vae.check(cfg.frames, cfg.height, cfg.width)
        codec = {"name": "small_vae", "folder": str(args.codec_folder.resolve())}
        model.update(latent_channels=vae.channels, sample_height=cfg.height // vae.factor,
                     sample_width=cfg.width // vae.factor)
    if args.codec_factor is not None:
        F = args.codec_factor
        if F < 1 or cfg.height % F or cfg.width % F:
            raise InputError(f"--codec-factor {F}: must be >= 1 and divide the preset's {cfg.height}x{cfg.width}")
        codec["factor"] = F
        model.update(latent_channels=3 * F * F, sample_height=cfg.height // F, sample_width=cfg.width // F)
    if args.depth_curve is not None:
        if not 0 <= args.depth_curve <= 1000:
            raise InputError(f"--depth-curve must be in [0, 1000], got {args.depth_curve}")
        codec["depth_curve"] = args.depth_curve
    if args.patch is not None:
        if args.patch < 1:
            raise InputError(f"--patch must be at least 1, got {args.patch}")
        model["patch"] = args.patch
    out = {"codec": codec if "name" in codec else {**cfg.codec, **codec}} if codec else {}
    if model:
        out["model"] = {**cfg.model, **model}
    return out


def run(args) -> int:
    from dataclasses import replace

    if args.max_steps < 1:
        raise InputError(f"--max-steps must be at least 1, got {args.max_steps}")
    cfg = PRESETS[args.preset].train
    overrides = {k: v for k, v in (("batch_size", args.batch_size), ("seed", args.seed), ("vae", args.vae),
                                   ("t5", args.t5), ("parallel", args.parallel),
                                   ("modalities", args.modalities and batches.check_modalities(args.modalities)))
                 if v is not None}
    if args.keyframes is not None:       # the clip length is the fitted keyframe count
        from .keyframes import check_keyframe_count

        overrides.update(keyframes=True, frames=check_keyframe_count(args.keyframes))
        if args.sizes:
            raise InputError("--sizes with --keyframes: keyframe clips take the preset's size and N frames")
    overrides.update(_codec_overrides(cfg, args))
    if not 0 <= args.workers <= 64:
        raise InputError(f"--workers must be in 0..64, got {args.workers}")
    overrides["workers"] = args.workers
    if overrides.get("batch_size", 1) < 1:
        raise InputError(f"--batch-size must be at least 1, got {args.batch_size}")
    data = args.data[0] if len(args.data) == 1 else args.data
    for name in ("weights", "sizes"):
        given = getattr(args, name)
        if given is not None and len(given) != len(args.data):
            raise InputError(f"--{name}: {len(given)} values for {len(args.data)} datasets")
    sizes = [_size(s) for s in args.sizes] if args.sizes else None
    rows = train(data, args.out, replace(cfg, **overrides), args.max_steps, args.resume,
                 progress=not args.quiet, rrd=args.rrd, weights=args.weights, sizes=sizes, device=args.device)
    last = rows[-1] if rows else {"step": args.max_steps, "loss": float("nan")}
    import os

    if os.environ.get("RANK", "0") == "0":
        print(f"trained to step {last['step']} (loss {last['loss']:.4g}); run in {args.out}")
    return 0
