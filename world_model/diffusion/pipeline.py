"""`TesserActPipeline`: the RGB-DN world model as one diffusers-style object, for a training run
folder or a released TesserAct checkpoint folder alike.

    pipe = TesserActPipeline.from_pretrained("CogVideoX-5b-I2V-tesseract")   # a released folder
    pipe = runs.load_pipeline("runs/paper")                                   # a training run
    out = pipe(image, "pick up the apple Google Robot", depth=d, normal=n, num_frames=49,
               guidance=Guidance(7.5, 1.5), generator=torch.Generator().manual_seed(0))
    out.rgb [T, H, W, 3] uint8 · out.depth [T, H, W] relative (0 = near) · out.normal [T, H, W, 3]

Inputs: image uint8 [H, W, 3] (RGB), depth metres [H, W] (0 = invalid), normals [H, W, 3] in the
OpenCV camera frame; resized to the model's size. `world-model generate`, `sample` and `evaluate`
load through the same code (`load_run` takes a released folder: `load_released_run`).

A released folder: the transformer folder the release's training writes (`.../transformer`:
config.json + diffusion_pytorch_model*.safetensors, released.py) or a CogVideoX-5b-I2V pipeline
folder holding one under `transformer/`, with the CogVideoX VAE (`vae/`) and the T5 encoder
(`text_encoder/` + `tokenizer/`) in that folder or beside the transformer folder, as in
CogVideoX-5b-I2V's own layout. Sampled as released: the release objective (v-prediction, zero
terminal SNR), CogVideoXDPMScheduler with CogVideoX-5b-I2V's scheduler config, the release's
guidance (sample.py); at the release inference's 49 x 480 x 640 when the transformer's base grid
is CogVideoX-5b-I2V's (60 x 90 latents), at the base grid's own size otherwise (tiny test models).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from dataengine.api import InputError

from . import batches
from . import modality_images as M
from .sample import Guidance, sample

RELEASE_SIZE = (49, 480, 640)            # frames, height, width of inference/inference_rgbdn_sft.py
CLASS_NAME = "CogVideoXTransformer3DModel"


@dataclass
class RGBDNFrames:
    rgb: np.ndarray                      # [T, H, W, 3] uint8
    depth: np.ndarray | None             # [T, H, W] float32, relative depth, 0 = near
    normal: np.ndarray | None            # [T, H, W, 3] float32, unit, OpenCV camera frame


@dataclass(frozen=True)
class ReleasedParts:
    transformer: Path
    vae: Path
    text: Path                           # holds text_encoder/ and tokenizer/


def transformer_folder(folder: Path) -> Path | None:
    """The CogVideoX transformer folder in `folder` (itself or its transformer/), or None."""
    for cand in (folder, folder / "transformer"):
        cfg = cand / "config.json"
        if cfg.is_file():
            try:
                data = json.loads(cfg.read_text())
            except (OSError, ValueError):
                continue
            if isinstance(data, dict) and (data.get("_class_name") == CLASS_NAME or "num_attention_heads" in data):
                return cand
    return None


def is_released_folder(folder: Path) -> bool:
    """A released / CogVideoX folder rather than a run folder (runs have checkpoints/)."""
    folder = Path(folder)
    return folder.is_dir() and not (folder / "checkpoints").exists() and transformer_folder(folder) is not None


def released_parts(folder: Path) -> ReleasedParts:
    """The transformer, VAE and T5 folders of a released folder; a named error for what is missing."""
    folder = Path(folder)
    tf = transformer_folder(folder)
    if tf is None:
        raise InputError(f"{folder}: no CogVideoX transformer config.json here or in {folder / 'transformer'}")
    roots = list(dict.fromkeys([folder, tf.parent]))
    vae = next((r / "vae" for r in roots if (r / "vae" / "config.json").is_file()), None)
    text = next((r for r in roots if (r / "text_encoder").is_dir() and (r / "tokenizer").is_dir()), None)
    missing = []
    if vae is None:
        missing.append("the CogVideoX VAE (" + ", ".join(str(r / "vae" / "config.json") for r in roots) + ")")
    if text is None:
        missing.append("the T5 text encoder (" + ", ".join(f"{r / 'text_encoder'} + {r / 'tokenizer'}"
                                                          for r in roots) + ")")
    if missing:
        raise InputError(f"{folder}: a released TesserAct folder needs, beside its transformer {tf}: "
                         + "; ".join(missing) + " (CogVideoX-5b-I2V's vae/, text_encoder/, tokenizer/)")
    return ReleasedParts(tf, vae, text)


def load_released_run(folder: Path, device="cpu", dtype=torch.float32):
    """What `runs.load_run` returns, for a released folder: (model, schedule, codec, text
    encoder, config dict, transformer folder)."""
    from .codec import CogVideoXVAE
    from .released import load_released
    from .schedule import Schedule
    from world_model.common.text import T5Text

    parts = released_parts(folder)
    model = load_released(parts.transformer, dtype=dtype).to(device).eval()
    mcfg = model.cfg
    codec = CogVideoXVAE(parts.vae)
    if codec.channels != mcfg.latent_channels:
        raise InputError(f"{parts.vae}: the VAE gives {codec.channels} latent channels, the transformer "
                         f"{parts.transformer} takes {mcfg.latent_channels}")
    text = T5Text(parts.text, mcfg.max_text_tokens, device=device)
    if text.dim != mcfg.text_dim:
        raise InputError(f"{parts.text}: the text encoder gives {text.dim}-d tokens, the transformer takes "
                         f"{mcfg.text_dim}-d")
    return model, Schedule("release"), codec, text, released_size(mcfg, codec), parts.transformer


def released_size(mcfg, codec) -> dict:
    """The config dict a run would have: the size samples are made at, all three modalities."""
    if (mcfg.sample_height, mcfg.sample_width) == (60, 90):
        frames, height, width = RELEASE_SIZE
    else:
        frames = (mcfg.sample_frames - 1) * codec.temporal + 1
        height, width = mcfg.sample_height * 8, mcfg.sample_width * 8
    return {"frames": frames, "height": height, "width": width, "objective": "release",
            "modalities": list(batches.MODALITIES), "released": True}


class TesserActPipeline:
    def __init__(self, model, schedule, codec, text_encoder, config: dict, source: Path, checkpoint: Path):
        self.model, self.schedule, self.codec, self.text_encoder = model, schedule, codec, text_encoder
        self.config, self.source, self.checkpoint = config, Path(source), Path(checkpoint)

    @classmethod
    def from_pretrained(cls, folder: str | Path, device="cpu", dtype=torch.float32) -> "TesserActPipeline":
        """A released folder (this module's docstring). A training run folder opens with
        `runs.load_pipeline(run)` (run folders are runs.load_run's, which imports this)."""
        folder = Path(folder)
        if not is_released_folder(folder):
            raise InputError(f"{folder}: not a released TesserAct folder (no CogVideoX transformer config.json "
                             "here or in transformer/); a training run folder opens with "
                             "world_model.diffusion.runs.load_pipeline(run)")
        return cls.from_loaded(load_released_run(folder, device, dtype), folder)

    @classmethod
    def from_loaded(cls, loaded: tuple, source: Path) -> "TesserActPipeline":
        """From what `runs.load_run` / `load_released_run` return."""
        return cls(*loaded[:5], source, loaded[5])

    @property
    def device(self) -> torch.device:
        return next(self.model.parameters()).device

    @property
    def modalities(self) -> tuple[str, ...]:
        return tuple(self.config.get("modalities", batches.MODALITIES))

    def encode_prompt(self, prompts: list[str]) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(text, unconditional text): the latter is the empty prompt's embedding when sampling as
        released, None (zeros) for runs trained with zeroed-text dropout."""
        text = self.text_encoder(list(prompts))
        uncond = self.schedule.unconditional_text(self.text_encoder, len(prompts))
        return text, uncond

    def predict_item(self, item: dict, prompt: str, frames: int, seed: int = 0, steps: int | None = None,
                     guidance: Guidance | None = None, generator: torch.Generator | None = None) -> torch.Tensor:
        """Decoded images [frames', 9, H, W] in [-1, 1] (RGB | depth | normals) from a loader-like
        first-frame item (generate.first_frame); frames' is what the codec returns for `frames`."""
        b = batches.make_batch(batches.collate([item], self.modalities), self.codec)
        text, uncond = self.encode_prompt([prompt])
        dev, dtype = self.device, next(self.model.parameters()).dtype
        z = sample(self.model, self.schedule, b.cond[:, :1].to(dev, dtype), self.codec.latent_frames(frames),
                   text.to(dev, dtype), seed=seed, steps=steps, guidance=guidance,
                   uncond_text=None if uncond is None else uncond.to(dev, dtype), generator=generator)
        return batches.decode(self.codec, z.float().cpu())[0]

    def predict_clip(self, item: dict, seed: int = 0, steps: int | None = None, guidance: Guidance | None = None,
                     where: str = "") -> dict[str, np.ndarray]:
        """The run's RGB, relative depth and normals [T, H, W(, C)] for a loader item's clip, from its
        first frame, instruction and robot (what `world-model sample`, `evaluate` and Table 2's
        baselines predict); only the modalities the run learnt (an RGB-only run: RGB, with RGB-only
        conditioning). The clip and the sampled video are checked (clip_checks.py,
        output_checks.py); `where` (the run) starts the error messages."""
        from world_model.common.text import prompt
        from world_model.text_input import check_text

        from .clip_checks import check_finite
        from .moving_pixels import video_arrays
        from .output_checks import check_sampled

        check_finite(item)
        key = item.get("key")
        words = [check_text(str(item[f]), f"clip {key!r}: {f}") for f in ("instruction", "embodiment")]
        video = self.predict_item(item, prompt(*words), item["rgb"].shape[0], seed, steps, guidance)[None]
        check_sampled(video[:, :, :3], item["rgb"][:1], f"{where + ': ' if where else ''}clip {key!r}, seed {seed}")
        arrays = video_arrays(video)
        return {m: arrays[m] for m in batches.check_modalities(self.modalities)}

    def __call__(self, image: np.ndarray, prompt: str, depth: np.ndarray | None = None,
                 normal: np.ndarray | None = None, num_frames: int | None = None,
                 guidance: Guidance | None = None, generator: torch.Generator | None = None,
                 steps: int | None = None, seed: int = 0) -> RGBDNFrames:
        from .first_frame import frame_item

        frame = _checked_frame(image, depth, normal)
        item = frame_item(frame, (self.config["height"], self.config["width"]), "image")
        video = self.predict_item(item, prompt, num_frames or self.config["frames"], seed, steps, guidance, generator)
        return frames_from_images(video, self.modalities)


def frames_from_images(video: torch.Tensor, modalities=batches.MODALITIES) -> RGBDNFrames:
    """[T, 9, H, W] model images -> arrays (depth and normals only where the run predicts them)."""
    v = video[None]
    rgb = M.image_to_rgb(v[:, :, :3])[0].permute(0, 2, 3, 1).numpy()
    depth = M.image_to_relative_depth(v[:, :, 3:6])[0, :, 0].numpy().astype(np.float32)
    normal = M.image_to_normals(v[:, :, 6:9])[0].permute(0, 2, 3, 1).numpy().astype(np.float32)
    return RGBDNFrames(rgb, depth if "depth" in modalities else None, normal if "normal" in modalities else None)


def _checked_frame(image, depth, normal) -> dict[str, np.ndarray]:
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise InputError(f"image: expected uint8 RGB [H, W, 3], got {image.dtype} {list(image.shape)}")
    frame = {"rgb": image}
    for name, value, tail in (("depth", depth, ()), ("normal", normal, (3,))):
        if value is None:
            continue
        arr = np.asarray(value, dtype=np.float32)
        if arr.shape != image.shape[:2] + tail or not np.isfinite(arr).all():
            raise InputError(f"{name}: expected finite float {list(image.shape[:2] + tail)} (the image's size), "
                             f"got {list(arr.shape)}")
        if name == "depth" and (arr < 0).any():
            raise InputError("depth: negative values (metres, 0 = invalid)")
        frame[name] = arr
    return frame
