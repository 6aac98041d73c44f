"""Training the RGB-DN world model: an explicit loop (nanoGPT / DiT style) over `open_dataset` clips.

    world-model train DATA --preset tiny --out RUN [--max-steps N] [--resume]

Per step: a batch of clips -> images -> latents (codec) -> a timestep and noise per sample ->
the model's prediction on [x_t, first-frame conditioning] -> per-modality MSE against the
objective's target, masked by what each sample has -> AdamW with linear warm-up, gradient
clipping, EMA. The text is dropped (zeroed) for 10 % of the samples, so that sampling can use
classifier-free guidance. Checkpoints (dataengine.models.checkpoint) hold model, EMA, optimizer,
the noise generator's state and the data position, so a resumed run continues with the losses an
uninterrupted run would have had. Metrics go to RUN/metrics.jsonl, one line per step.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from dataengine.errors import InputError
from dataengine.models.checkpoint import latest_checkpoint, load_checkpoint, save_checkpoint

from . import batches
from .codec import CogVideoXVAE, PixelUnshuffle
from .model import RGBDNTransformer, get_preset
from .schedule import Schedule


@dataclass(frozen=True)
class TrainConfig:
    preset: str = "tiny"
    frames: int = 9                 # frames per clip (evenly spaced over the episode)
    height: int = 32
    width: int = 32
    batch_size: int = 4
    lr: float = 3e-4
    betas: tuple[float, float] = (0.9, 0.95)
    weight_decay: float = 1e-3
    warmup: int = 20
    grad_clip: float = 1.0
    ema: float = 0.99
    text_dropout: float = 0.1
    objective: str = "residual"
    modalities: tuple[str, ...] = ("rgb", "depth", "normal")   # ("rgb",): the RGB-only twin (Table 2)
    checkpoint_every: int = 100
    seed: int = 0
    vae: str | None = None          # a local AutoencoderKLCogVideoX folder (full-size presets)
    t5: str | None = None           # a local T5 encoder folder (the paper preset's text)
    model: dict = field(default_factory=dict)   # ModelConfig overrides (tests: smaller still)


TRAIN_PRESETS = {
    "tiny": TrainConfig(),
    "small": TrainConfig(preset="small", frames=13, height=64, width=64, lr=2e-4),
    "paper": TrainConfig(preset="paper", frames=49, height=480, width=640, batch_size=1, lr=5e-5,
                         warmup=200, objective="release", checkpoint_every=1000),
}


class Trainer:
    def __init__(self, data, out: Path, cfg: TrainConfig, weights=None, sizes=None):
        self.data, self.out, self.cfg = data, Path(out), cfg
        self.weights, self.sizes = weights, sizes
        self.codec = self._codec()
        mcfg = get_preset(cfg.preset, **cfg.model)
        if mcfg.latent_channels != self.codec.channels:
            raise InputError(f"preset {cfg.preset!r} has {mcfg.latent_channels} latent channels, the codec "
                             f"{self.codec.describe()['name']} gives {self.codec.channels}")
        batches.check_modalities(cfg.modalities)
        torch.manual_seed(cfg.seed)
        self.model = RGBDNTransformer(mcfg)
        self.schedule = Schedule(cfg.objective)
        if self.schedule.residual:
            self.model.zero_output()
        self.ema = {k: v.detach().clone() for k, v in self.model.state_dict().items()}
        self.opt = torch.optim.AdamW(self.model.parameters(), lr=cfg.lr, betas=cfg.betas,
                                     weight_decay=cfg.weight_decay)
        self.sched = self.schedule.scheduler("ddpm")
        self.text = _text_encoder(mcfg, cfg.t5)
        self.gen = torch.Generator().manual_seed(cfg.seed)
        self.step, self.epoch, self.batch_in_epoch = 0, 0, 0
        self.rank, self.world = _init_distributed()
        self.net = self.model
        if self.world > 1:   # gradients averaged over ranks; every rank holds the same weights
            from torch.nn.parallel import DistributedDataParallel

            self.net = DistributedDataParallel(self.model)

    def _codec(self):
        if self.cfg.vae:
            return CogVideoXVAE(self.cfg.vae)
        if self.cfg.preset == "paper":
            raise InputError("the paper preset trains on CogVideoX VAE latents: give --vae DIR "
                             "(a local AutoencoderKLCogVideoX folder, e.g. CogVideoX-5b-I2V/vae)")
        return PixelUnshuffle(2)

    # -- data ----------------------------------------------------------------------------------
    def dataset(self):
        """The train split of DATA, or a weighted mixture of several (dataengine.mixture): each
        member at its own size and frame count (`sizes`: (H, W, frames) per member or None)."""
        from dataengine import open_dataset
        from dataengine.mixture import open_mixture

        paths = [self.data] if isinstance(self.data, str) else list(self.data)
        sizes = self.sizes or [None] * len(paths)
        # rank 0 of 1 on every rank: each rank reads the global batch and trains on its slice, so a
        # run's samples, noise and losses do not depend on the number of ranks.
        default = (self.cfg.height, self.cfg.width, self.cfg.frames)
        members = [open_dataset(p, split="train", modalities=list(self.cfg.modalities),
                                num_frames=(s or default)[2], resize=tuple((s or default)[:2]),
                                shuffle=True, seed=self.cfg.seed, rank=0, world_size=1)
                   for p, s in zip(paths, sizes)]
        if len(members) == 1:
            return members[0]
        return open_mixture(members, self.weights or [1.0] * len(members), seed=self.cfg.seed)

    def batches(self):
        """Collated batches (of one clip shape) forever, resuming at the saved position."""
        from torch.utils.data import DataLoader

        ds = self.dataset()
        while True:
            ds.set_epoch(self.epoch)
            loader = DataLoader(ds, batch_size=None)
            for i, batch in enumerate(batches.bucket_batches(loader, self.cfg.batch_size, self.cfg.modalities)):
                if i < self.batch_in_epoch:
                    continue            # resuming mid-epoch: these were trained on already
                self.batch_in_epoch = i + 1
                yield batch
            if self.batch_in_epoch == 0:
                raise InputError(f"{self.data}: no complete batch of {self.cfg.batch_size} clips "
                                 f"in the train split")
            self.epoch, self.batch_in_epoch = self.epoch + 1, 0

    # -- one step ------------------------------------------------------------------------------
    def loss(self, batch: dict) -> tuple[torch.Tensor, float, dict]:
        """(this rank's loss to back-propagate, the global batch's loss, its parts per modality).

        Every rank prepares the whole global batch with the same generator (so the noise, timesteps
        and dropouts of a sample do not depend on the number of ranks) and runs the model on its
        slice; the loss is scaled so that DDP's gradient average is the global batch's gradient."""
        b = batches.make_batch(batch, self.codec, self.gen, augment=True)
        B = b.z.shape[0]
        x0 = b.z - b.first if self.schedule.residual else b.z
        noise = torch.randn(x0.shape, generator=self.gen)
        t = torch.randint(0, self.schedule.train_steps, (B,), generator=self.gen)
        x_t = self.schedule.noisy(self.sched, x0, noise, t)
        drop = (torch.rand(B, generator=self.gen) < self.cfg.text_dropout).float().view(-1, 1, 1)
        target = self.schedule.target(self.sched, x0, noise, t)
        s = self._slice(B)
        text = self.text(b.prompts[s]) * (1 - drop[s])
        pred = self.net(batches.model_input(x_t[s], b.cond[s]), text, t[s])
        per = (pred - target[s]).square().unflatten(2, (3, -1)).mean(dim=(1, 3, 4, 5))   # [b, 3]
        total = b.mask.sum().clamp_min(1)                                            # global
        loss = self.world * (per * b.mask[s]).sum() / total
        sums = _sum_over_ranks((per.detach() * b.mask[s]).sum(dim=0), self.world)   # [3], global
        parts = {m: float(sums[k] / b.mask[:, k].sum().clamp_min(1)) for k, m in enumerate(batches.MODALITIES)}
        return loss, float(sums.sum() / total), parts

    def _slice(self, B: int) -> slice:
        if B % self.world:
            raise InputError(f"batch size {B} is not divisible by the {self.world} ranks")
        n = B // self.world
        return slice(self.rank * n, (self.rank + 1) * n)

    def update(self, loss: torch.Tensor) -> float:
        lr = self.cfg.lr * min(1.0, (self.step + 1) / max(1, self.cfg.warmup))
        for g in self.opt.param_groups:
            g["lr"] = lr
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        norm = torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.cfg.grad_clip)
        self.opt.step()
        with torch.no_grad():
            for k, v in self.model.state_dict().items():
                if v.dtype.is_floating_point:
                    self.ema[k].mul_(self.cfg.ema).add_(v.detach(), alpha=1 - self.cfg.ema)
                else:
                    self.ema[k].copy_(v)
        self.step += 1
        return float(norm)

    # -- checkpoints ---------------------------------------------------------------------------
    def save(self) -> Path:
        opt = self.opt.state_dict()
        tensors = {"model": self.model.state_dict(), "ema": self.ema,
                   "optimizer": _flatten_optimizer(opt), "rng": {"noise": self.gen.get_state()}}
        state = {"step": self.step, "epoch": self.epoch, "batch_in_epoch": self.batch_in_epoch,
                 "optimizer_meta": _optimizer_meta(opt)}
        config = {"train": asdict(self.cfg), "model": self.model.config_dict(),
                  "data": str(self.data), "codec": self.codec.describe(), "text": self.text.describe()}
        return save_checkpoint(self.out, self.step, tensors, config, state)

    def restore(self, folder: Path) -> None:
        tensors, config, state = load_checkpoint(folder, ("model", "ema", "optimizer", "rng"))
        self.model.load_state_dict(tensors["model"])
        self.ema = tensors["ema"]
        self.opt.load_state_dict(_unflatten_optimizer(tensors["optimizer"], state["optimizer_meta"]))
        self.gen.set_state(tensors["rng"]["noise"])
        self.step, self.epoch, self.batch_in_epoch = state["step"], state["epoch"], state["batch_in_epoch"]


def train(data, out: Path, cfg: TrainConfig, max_steps: int, resume: bool = False,
          progress: bool = True, max_seconds: float | None = None, rrd: Path | None = None,
          weights=None, sizes=None) -> list[dict]:
    """Train until `max_steps` optimizer steps in all, or `max_seconds` of this call (a checkpoint
    at the end either way); returns this call's metric rows. `rrd`: also log the loss curves (total
    and per modality, gradient norm) to a rerun recording there. `data`: one dataset, or a list
    mixed with `weights` (sampling rates), each member at `sizes[i]` = (H, W, frames) or the
    config's size when None."""
    from tqdm import tqdm

    out = Path(out)
    trainer = Trainer(data, out, cfg, weights, sizes)
    lead = trainer.rank == 0                 # only rank 0 writes the run folder
    spec = {"train": asdict(cfg), "data": [str(d) for d in ([data] if isinstance(data, (str, Path)) else data)],
            "weights": weights, "sizes": sizes}
    if lead:
        _check_run_folder(out, spec, resume)
    if resume and (ckpt := latest_checkpoint(out)) is not None:
        trainer.restore(ckpt)
    if lead:
        out.mkdir(parents=True, exist_ok=True)
        (out / "train_config.json").write_text(json.dumps(spec, indent=1, sort_keys=True))
    rows, t0 = [], time.perf_counter()
    bar = tqdm(total=max_steps, initial=trainer.step, unit="step", desc="train", disable=not (progress and lead))
    log = open(out / "metrics.jsonl", "a") if lead else None
    curves = _Curves(rrd) if (lead and rrd is not None) else None
    try:
        for batch in trainer.batches():
            if trainer.step >= max_steps:
                break
            loss, value, parts = trainer.loss(batch)
            norm = trainer.update(loss)
            row = {"step": trainer.step, "loss": value, **parts, "grad_norm": norm,
                   "seconds": round(time.perf_counter() - t0, 3)}
            rows.append(row)
            bar.update(1)
            bar.set_postfix(loss=f"{value:.4f}")
            # every rank stops at the same step: rank 0's clock decides
            out_of_time = _any_rank(max_seconds is not None and time.perf_counter() - t0 >= max_seconds,
                                    trainer.world)
            if lead:
                log.write(json.dumps(row) + "\n")
                if curves is not None:
                    curves.log(row)
                if trainer.step % cfg.checkpoint_every == 0 or trainer.step >= max_steps or out_of_time:
                    log.flush()
                    trainer.save()
                    if curves is not None:      # a sample video beside the curves, per checkpoint
                        curves.log_sample(trainer, batch)
            if out_of_time:
                break
    finally:
        bar.close()
        if log is not None:
            log.close()
        if curves is not None:
            curves.close()
    return rows


class _Curves:
    """Loss curves in a rerun recording (timeline "step")."""

    def __init__(self, path: Path):
        import rerun as rr

        self.rr = rr
        self.rec = rr.RecordingStream("world_model_train")
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self.rec.set_sinks(rr.FileSink(str(path)))

    def log(self, row: dict) -> None:
        self.rec.set_time("step", sequence=row["step"])
        for name in ("loss", "rgb", "depth", "normal", "grad_norm"):
            self.rec.log(f"train/{name}", self.rr.Scalars(row[name]))

    def log_sample(self, trainer: "Trainer", batch: dict, steps: int = 10) -> None:
        """The current model's prediction for the batch's first clip (RGB | depth | normals over the
        truth), as images on the "frame" timeline under samples/step_N."""
        from . import modalities as M
        from .sample import Guidance, sample

        one = {k: (v[:1] if hasattr(v, "shape") or isinstance(v, list) else v) for k, v in batch.items()}
        b = batches.make_batch(one, trainer.codec)
        text = trainer.text(b.prompts)
        z = sample(trainer.model.eval(), trainer.schedule, b.cond[:, :1], b.z.shape[1], text, seed=0,
                   steps=steps, guidance=Guidance(1.0, 1.0))
        trainer.model.train()
        pred, truth = batches.decode(trainer.codec, z)[0], batches.images(one)[0]
        for t in range(pred.shape[0]):
            self.rec.set_time("frame", sequence=t)
            rows = [torch.cat([v[t, 0:3], v[t, 3:6], v[t, 6:9]], dim=2) for v in (pred, truth)]
            img = M.image_to_rgb(torch.cat(rows, dim=1)[None, None])[0, 0].permute(1, 2, 0).numpy()
            self.rec.log(f"samples/step_{trainer.step:06d}", self.rr.Image(img))

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()


def _size(text: str) -> tuple[int, int, int]:
    parts = text.lower().split("x")
    if len(parts) != 3 or not all(p.isdigit() and 0 < int(p) <= 4096 for p in parts):
        raise InputError(f"--sizes {text!r}: expected HxWxFRAMES, e.g. 32x32x9")
    return int(parts[0]), int(parts[1]), int(parts[2])


def _init_distributed() -> tuple[int, int]:
    """(rank, world size): from torchrun's environment (gloo on CPU, nccl on CUDA), else (0, 1)."""
    import os

    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return 0, 1
    import torch.distributed as dist

    if not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    return dist.get_rank(), dist.get_world_size()


def _sum_over_ranks(x: torch.Tensor, world: int) -> torch.Tensor:
    if world > 1:
        import torch.distributed as dist

        x = x.clone()
        dist.all_reduce(x)
    return x


def _any_rank(flag: bool, world: int) -> bool:
    return bool(_sum_over_ranks(torch.tensor([float(flag)]), world)[0] > 0)


def _check_run_folder(out: Path, spec: dict, resume: bool) -> None:
    """A run folder is continued only with --resume and the same data and configuration."""
    saved = out / "train_config.json"
    if not saved.is_file():
        return
    if not resume:
        raise InputError(f"{out}: holds a training run; pass --resume to continue it or choose another --out")
    if json.loads(saved.read_text()) != json.loads(json.dumps(spec)):
        raise InputError(f"{out}: was trained with another configuration or data ({saved}); resume with the same")


def _text_encoder(mcfg, t5: str | None):
    from .text import MiniLMText, T5Text

    text = T5Text(t5, mcfg.max_text_tokens) if t5 else MiniLMText(mcfg.max_text_tokens)
    if text.dim != mcfg.text_dim:
        raise InputError(f"the model takes {mcfg.text_dim}-d text tokens, the text encoder "
                         f"{text.describe()['name']} gives {text.dim}-d" + ("" if t5 else " (give --t5 DIR)"))
    return text


def _flatten_optimizer(opt_state: dict) -> dict[str, torch.Tensor]:
    out = {}
    for pid, st in opt_state["state"].items():
        for name, value in st.items():
            if torch.is_tensor(value):
                out[f"{pid}.{name}"] = value
    return out


def _optimizer_meta(opt_state: dict) -> dict:
    scalars = {str(pid): {k: v for k, v in st.items() if not torch.is_tensor(v)}
               for pid, st in opt_state["state"].items()}
    return {"param_groups": opt_state["param_groups"], "scalars": scalars}


def _unflatten_optimizer(tensors: dict[str, torch.Tensor], meta: dict) -> dict:
    state: dict[int, dict] = {}
    for key, value in tensors.items():
        pid, name = key.split(".", 1)
        state.setdefault(int(pid), {})[name] = value
    for pid, scalars in meta["scalars"].items():
        state.setdefault(int(pid), {}).update(scalars)
    return {"state": state, "param_groups": meta["param_groups"]}


# -- the `world-model train` verb (world_model/cli.py) ---------------------------------------------

def add_arguments(p) -> None:
    p.add_argument("data", nargs="+", help="dataset folder(s), manifest(s) or shard(s): their train "
                   "splits; several are mixed (--weights)")
    p.add_argument("--weights", type=float, nargs="+", help="sampling rate per dataset (default: equal)")
    p.add_argument("--sizes", nargs="+", help="HxWxFRAMES per dataset (default: the preset's), e.g. "
                   "32x32x9 48x64x5; batches hold clips of one size")
    p.add_argument("--preset", default="tiny", choices=sorted(TRAIN_PRESETS), help="model and run preset")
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
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    from dataclasses import replace

    if args.max_steps < 1:
        raise InputError(f"--max-steps must be at least 1, got {args.max_steps}")
    cfg = TRAIN_PRESETS[args.preset]
    overrides = {k: v for k, v in (("batch_size", args.batch_size), ("seed", args.seed), ("vae", args.vae),
                                   ("t5", args.t5),
                                   ("modalities", args.modalities and batches.check_modalities(args.modalities)))
                 if v is not None}
    if overrides.get("batch_size", 1) < 1:
        raise InputError(f"--batch-size must be at least 1, got {args.batch_size}")
    data = args.data[0] if len(args.data) == 1 else args.data
    for name in ("weights", "sizes"):
        given = getattr(args, name)
        if given is not None and len(given) != len(args.data):
            raise InputError(f"--{name}: {len(given)} values for {len(args.data)} datasets")
    sizes = [_size(s) for s in args.sizes] if args.sizes else None
    rows = train(data, args.out, replace(cfg, **overrides), args.max_steps, args.resume,
                 progress=not args.quiet, rrd=args.rrd, weights=args.weights, sizes=sizes)
    last = rows[-1] if rows else {"step": args.max_steps, "loss": float("nan")}
    import os

    if os.environ.get("RANK", "0") == "0":
        print(f"trained to step {last['step']} (loss {last['loss']:.4g}); run in {args.out}")
    return 0
