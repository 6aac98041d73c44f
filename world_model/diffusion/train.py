"""Training the RGB-DN world model: an explicit loop (nanoGPT / DiT style) over `open_dataset` clips.

    world-model train DATA --preset tiny --out RUN [--max-steps N] [--resume]   (train_cli.py)

Per step: a batch of clips -> images -> latents (codec) -> a timestep and noise per sample ->
the model's prediction on [x_t, first-frame conditioning] -> per-modality MSE against the
objective's target, masked by what each sample has -> AdamW with linear warm-up, gradient
clipping, EMA. The text is dropped (zeroed) for 10 % of the samples, so that sampling can use
classifier-free guidance. Checkpoints (dataengine.models.checkpoint) hold model, EMA, optimizer,
the noise generator's state and the data position, so a resumed run continues with the losses an
uninterrupted run would have had. Metrics go to RUN/metrics.jsonl, one line per step.

Randomness (noise, timesteps, dropouts) comes from one CPU generator and batches are prepared on
the CPU, so the same run gives the same losses on any device and number of ranks (distributed.py);
the model, its forward (bf16 autocast where the preset asks) and the optimizer run on `device`.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict
from pathlib import Path

import torch

from dataengine.api import InputError, RunLock, atomic_write_bytes, save_checkpoint

from . import batches
from . import distributed as D
from . import presets
from .cpu_bf16 import step_context
from .curves import Curves
from .keyframes import KeyframeClips, check_keyframe_count
from .model import RGBDNTransformer
from .schedule import Schedule
from .resume import restore_point
from .train_config import TrainConfig
from .train_state import check_run_folder, flatten_optimizer, keep_metrics_until

__all__ = ["TRAIN_PRESETS", "NonFiniteError", "TrainConfig", "Trainer", "run_identity", "train"]

PRECISIONS = ("fp32", "bf16")


# each preset's training config (presets.py holds the one table)
TRAIN_PRESETS = {name: p.train for name, p in presets.PRESETS.items()}


class NonFiniteError(InputError):
    """A non-finite loss, gradient or weight: training stops before it reaches the weights or a
    checkpoint (exit 2: the data is the usual cause, e.g. an inf depth pixel)."""


def run_identity(cfg: TrainConfig) -> dict:
    """The configuration a resumed run must match (how it is parallelised does not change it)."""
    # keyframes=False and no codec overrides are left out: runs from before the options resume as they were
    return {k: v for k, v in asdict(cfg).items()
            if k not in ("parallel", "workers") and not (k in ("keyframes", "codec") and not v)}


class ClipBatches(torch.utils.data.IterableDataset):
    """A clip dataset's clips as training batches (batches.bucket_batches), made where the clips are
    decoded: from a DataLoader worker one collated batch crosses to the training process, not each
    clip's dozen tensors (each a shared-memory handle: 8 ms a clip, measured)."""

    def __init__(self, clips, batch_size: int, modalities):
        self.clips, self.batch_size, self.modalities = clips, batch_size, modalities

    def set_epoch(self, epoch: int) -> None:
        self.clips.set_epoch(epoch)

    def __iter__(self):
        return batches.bucket_batches(iter(self.clips), self.batch_size, self.modalities)


class Trainer:
    def __init__(self, data, out: Path, cfg: TrainConfig, weights=None, sizes=None, device: str = "auto"):
        self.data, self.out, self.cfg = data, Path(out), cfg
        self.weights, self.sizes = weights, sizes
        _check_config(cfg)
        self.rank, self.world = D.init_distributed()
        self.device = _device(device, self.world)
        self.codec = presets.get(cfg.preset).training_codec(cfg.vae, cfg.codec)
        mcfg = presets.model_config(cfg.preset, **cfg.model)
        if mcfg.latent_channels != self.codec.channels:
            raise InputError(f"preset {cfg.preset!r} has {mcfg.latent_channels} latent channels, the codec "
                             f"{self.codec.describe()['name']} gives {self.codec.channels}")
        torch.manual_seed(cfg.seed)
        self.model = RGBDNTransformer(mcfg)
        self.schedule = Schedule(cfg.objective)
        self.schedule.prepare_model(self.model)
        self.model.to(self.device)
        if cfg.grad_checkpointing:
            self.model.transformer.enable_gradient_checkpointing()
        self.net = D.wrap(self.model, cfg.parallel, self.world)     # FSDP shards self.model in place
        self.ema = {k: v.detach().clone() for k, v in self.model.state_dict().items()}
        self.opt = torch.optim.AdamW(self.model.parameters(), lr=cfg.lr, betas=cfg.betas,
                                     weight_decay=cfg.weight_decay)
        self.sched = self.schedule.training_scheduler()
        self.text = _text_encoder(mcfg, cfg.t5)
        self.gen = torch.Generator().manual_seed(cfg.seed)
        self.step, self.epoch, self.batch_in_epoch = 0, 0, 0

    # -- data ----------------------------------------------------------------------------------
    def dataset(self):
        """The train split of DATA, or a weighted mixture of several (dataengine.mixture): each
        member at its own size and frame count (`sizes`: (H, W, frames) per member or None)."""
        from dataengine import open_dataset
        from dataengine.api import open_mixture

        paths = [self.data] if isinstance(self.data, str) else list(self.data)
        sizes = self.sizes or [None] * len(paths)
        # rank 0 of 1 on every rank: each rank reads the global batch and trains on its slice, so a
        # run's samples, noise and losses do not depend on the number of ranks.
        default = (self.cfg.height, self.cfg.width, self.cfg.frames)
        # keyframe clips: the stored keyframes, fitted to the frame count afterwards (keyframes.py)
        members = [open_dataset(p, split="train", modalities=list(self.cfg.modalities),
                                num_frames=None if self.cfg.keyframes else (s or default)[2],
                                keyframes_only=self.cfg.keyframes, resize=tuple((s or default)[:2]),
                                shuffle=True, seed=self.cfg.seed, rank=0, world_size=1)
                   for p, s in zip(paths, sizes)]
        ds = members[0] if len(members) == 1 else open_mixture(members, self.weights or [1.0] * len(members),
                                                               seed=self.cfg.seed)
        return KeyframeClips(ds, self.cfg.frames) if self.cfg.keyframes else ds

    def batches(self):
        """Collated batches (of one clip shape) forever, resuming at the saved position."""
        from torch.utils.data import DataLoader

        ds = ClipBatches(self.dataset(), self.cfg.batch_size, self.cfg.modalities)
        while True:
            ds.set_epoch(self.epoch)
            # workers decode (and batch) on other cores; the loader partitions by worker, so one
            # worker reads exactly what the training process would (the same batches, the same run)
            n = self.cfg.workers
            loader = DataLoader(ds, batch_size=None, num_workers=n, multiprocessing_context="forkserver" if n else None)
            for i, batch in enumerate(loader):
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
        x0 = self.schedule.clean(b.z, b.first)
        noise = torch.randn(x0.shape, generator=self.gen)
        t = torch.randint(0, self.schedule.train_steps, (B,), generator=self.gen)
        x_t = self.schedule.noisy(self.sched, x0, noise, t)
        drop = (torch.rand(B, generator=self.gen) < self.cfg.text_dropout).float().view(-1, 1, 1)
        target = self.schedule.target(self.sched, x0, noise, t)
        s, dev = self._slice(B), self.device
        text = (self.text(b.prompts[s]) * (1 - drop[s])).to(dev)
        with torch.autocast(dev.type, dtype=torch.bfloat16, enabled=self.cfg.precision == "bf16"), \
                step_context(dev, self.cfg.precision):
            pred = self.net(batches.model_input(x_t[s], b.cond[s]).to(dev), text, t[s].to(dev))
        per = (pred.float() - target[s].to(dev)).square().unflatten(2, (3, -1)).mean(dim=(1, 3, 4, 5))  # [b, 3]
        mask = b.mask.to(dev)
        total = mask.sum().clamp_min(1)                                              # global
        loss = self.world * (per * mask[s]).sum() / total
        sums = D.sum_over_ranks((per.detach() * mask[s]).sum(dim=0), self.world).cpu()   # [3], global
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
        with step_context(self.device, self.cfg.precision):
            loss.backward()
        norm = torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.cfg.grad_clip)
        norm = norm.full_tensor() if D.is_sharded(self.model) else norm
        if not torch.isfinite(norm):     # one step with it would make every weight NaN
            raise NonFiniteError(f"step {self.step + 1}: the gradient norm is {float(norm)}")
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
    def save(self) -> Path | None:
        """Every rank calls this (gathering sharded state is collective); rank 0 writes."""
        opt_state = D.full_optimizer_state(self.model, self.opt)
        model, ema = D.full_model_state(self.model), D.full_tensors(self.ema)
        if self.rank != 0:              # the gathered copies live on rank 0 alone
            return None
        for name, state in (("model", model), ("ema", ema)):
            bad = next((k for k, v in state.items() if v.is_floating_point() and not torch.isfinite(v).all()), None)
            if bad is not None:
                raise NonFiniteError(f"step {self.step}: {name} weight {bad} is not finite; no checkpoint written")
        opt, opt_meta = flatten_optimizer(opt_state)
        tensors = {"model": model, "ema": ema, "optimizer": opt, "rng": {"noise": self.gen.get_state()}}
        state = {"step": self.step, "epoch": self.epoch, "batch_in_epoch": self.batch_in_epoch,
                 "optimizer_meta": opt_meta}
        config = {"train": asdict(self.cfg), "model": self.model.config_dict(),
                  "data": str(self.data), "codec": self.codec.describe(), "text": self.text.describe()}
        return save_checkpoint(self.out, self.step, tensors, config, state)

    def restore(self, run: Path) -> Path | None:
        """Every rank reads the (full) checkpoint and keeps its part: the newest one that passes
        train_state.restore_point's checks (a damaged newer one is named on stderr)."""
        point = restore_point(run, self.model, self.gen)
        if point is None:
            return None
        D.load_model_state(self.model, point.model)
        self.ema = D.shard_like(point.ema, self.ema)
        D.load_optimizer_state(self.model, self.opt, point.optimizer)
        self.gen.set_state(point.rng)
        self.step, self.epoch, self.batch_in_epoch = point.step, point.epoch, point.batch_in_epoch
        return point.folder


def train(data, out: Path, cfg: TrainConfig, max_steps: int, resume: bool = False,
          progress: bool = True, max_seconds: float | None = None, rrd: Path | None = None,
          weights=None, sizes=None, device: str = "auto") -> list[dict]:
    """Train until `max_steps` optimizer steps in all, or `max_seconds` of this call (a checkpoint
    at the end either way); returns this call's metric rows. `rrd`: also log the loss curves (total
    and per modality, gradient norm) to a rerun recording there. `data`: one dataset, or a list
    mixed with `weights` (sampling rates), each member at `sizes[i]` = (H, W, frames) or the
    config's size when None. Rank 0 holds RUN's lock (run_lock.py) throughout: a second training
    into the same folder is an InputError naming the first's PID."""
    from dataengine.api import latest_checkpoint, remove_temporaries

    out = Path(out)
    lock = RunLock(out) if int(os.environ.get("RANK", "0")) == 0 else None
    if lock is not None:
        lock.acquire()
        remove_temporaries(out)             # left by a run killed inside a checkpoint write
    try:
        trainer = _open_run(data, out, cfg, resume, weights, sizes, device)
        return _loop(trainer, cfg, max_steps, progress, max_seconds, rrd)
    except NonFiniteError as exc:
        kept = latest_checkpoint(out)          # every rank reads it: each says the same
        raise NonFiniteError(f"{out}: {exc}; training stopped, no checkpoint holds non-finite weights: "
                             + (f"{kept.name} stays the latest checkpoint" if kept else "no checkpoint was written")
                             + f" (check the data: dataengine verify {data})") from None
    finally:
        if lock is not None:
            lock.release()


def _loop(trainer: Trainer, cfg: TrainConfig, max_steps: int, progress: bool, max_seconds: float | None,
          rrd: Path | None) -> list[dict]:
    from tqdm import tqdm

    lead = trainer.rank == 0                 # only rank 0 writes the run folder
    rows, t0 = [], time.perf_counter()
    bar = tqdm(total=max_steps, initial=trainer.step, unit="step", desc="train", disable=not (progress and lead))
    log = open(trainer.out / "metrics.jsonl", "a") if lead else None
    curves = Curves(rrd) if (lead and rrd is not None) else None
    try:
        for batch in trainer.batches():
            if trainer.step >= max_steps:
                break
            loss, value, parts = trainer.loss(batch)
            if not math.isfinite(value):     # the same global value on every rank: all stop together
                raise NonFiniteError(f"step {trainer.step + 1}: the loss is {value} on samples "
                                     f"{', '.join(batch['key'][:4])}")
            norm = trainer.update(loss)
            row = {"step": trainer.step, "loss": value, **parts, "grad_norm": norm,
                   "seconds": round(time.perf_counter() - t0, 3)}
            rows.append(row)
            bar.update(1)
            bar.set_postfix(loss=f"{value:.4f}")
            # every rank stops at the same step: when any rank's clock has run out
            out_of_time = D.any_rank(max_seconds is not None and time.perf_counter() - t0 >= max_seconds,
                                     trainer.world)
            if lead:
                log.write(json.dumps(row) + "\n")
                if curves is not None:
                    curves.log(row)
            if trainer.step % cfg.checkpoint_every == 0 or trainer.step >= max_steps or out_of_time:
                _checkpoint(trainer, log, curves, batch)
            if out_of_time:
                break
    finally:
        bar.close()
        for f in (log, curves):
            if f is not None:
                f.close()
    return rows


def _open_run(data, out: Path, cfg: TrainConfig, resume: bool, weights, sizes, device: str) -> Trainer:
    """The trainer, resumed from the run folder's newest intact checkpoint with --resume (every rank
    reads it); rank 0 checks and records the run's identity and cuts metrics.jsonl back to the
    resumed step (steps after it are trained and logged again)."""
    paths = [data] if isinstance(data, (str, Path)) else data
    spec = {"train": run_identity(cfg), "data": [str(d) for d in paths], "weights": weights, "sizes": sizes}
    if int(os.environ.get("RANK", "0")) == 0:
        check_run_folder(out, spec, resume)      # before any rank builds a model
    trainer = Trainer(data, out, cfg, weights, sizes, device)
    if resume:
        trainer.restore(out)
    if trainer.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        keep_metrics_until(out / "metrics.jsonl", trainer.step)
        atomic_write_bytes(out / "train_config.json", json.dumps(spec, indent=1, sort_keys=True).encode())
    return trainer


def _checkpoint(trainer: Trainer, log, curves, batch: dict) -> None:
    """A checkpoint (every rank: gathering is collective) and, with --rrd, a sample video beside
    the curves (one process, or DDP's rank 0; a sharded model would need every rank to sample)."""
    if log is not None:
        log.flush()
    trainer.save()
    if curves is not None and not D.is_sharded(trainer.model):
        curves.log_sample(trainer, batch)


def _check_config(cfg: TrainConfig) -> None:
    batches.check_modalities(cfg.modalities)
    if cfg.keyframes:
        check_keyframe_count(cfg.frames, "keyframes: frames")
    if cfg.precision not in PRECISIONS:
        raise InputError(f"precision must be one of {', '.join(PRECISIONS)}, got {cfg.precision!r}")
    if cfg.parallel not in D.PARALLEL:
        raise InputError(f"parallel must be one of {', '.join(D.PARALLEL)}, got {cfg.parallel!r}")


def _device(name: str, world: int) -> torch.device:
    """The training device; under torchrun "auto" and "cuda" mean this process's GPU (LOCAL_RANK)."""
    from dataengine.api import resolve_device

    device = resolve_device(name, "world-model train --device")
    if device.type == "cuda" and device.index is None and world > 1:
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
    if device.type == "cuda":
        torch.cuda.set_device(device)
    return device


def _text_encoder(mcfg, t5: str | None):
    from world_model.common.text import MiniLMText, T5Text

    text = T5Text(t5, mcfg.max_text_tokens) if t5 else MiniLMText(mcfg.max_text_tokens)
    if text.dim != mcfg.text_dim:
        raise InputError(f"the model takes {mcfg.text_dim}-d text tokens, the text encoder "
                         f"{text.describe()['name']} gives {text.dim}-d" + ("" if t5 else " (give --t5 DIR)"))
    return text
