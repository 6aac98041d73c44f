"""`world-model generate`: an RGB-DN video from a first frame and an instruction, with a trained run
(or a released TesserAct / CogVideoX-5b-I2V folder: pipeline.py, sampled as released).

    world-model generate --image first.png --instruction "open the drawer" --run RUN --out DIR
                         [--depth D.npy|D.png [--depth-scale M]] [--normal N.npy]
                         [--embodiment franka_panda] [--seed S]
                         [--frames F] [--steps N] [--no-guidance] [--reconstruct [--near M --far M]]
                         [--layout dataset|tesseract]

DIR is a dataset folder (one sample: rgb, relative depth with 0 = near, normals in the OpenCV
camera frame; `open_dataset`, `dataengine inspect` and `world-model reconstruct` take it as it is)
plus DIR/preview.mp4, RGB | depth | normals side by side. The first frame's depth (a PNG or .npy
[H, W]: value x --depth-scale metres, default 0.001 = millimetres, as `dataengine annotate` reads
depth files; first_frame.py) and normals (.npy [H, W, 3], OpenCV camera frame) are optional:
without them that conditioning is zero, as for the 5 % of training samples whose conditioning
was dropped. Every input and option is checked before the model loads (sizes from file headers,
numbers within arg_bounds.py, text UTF-8); the sampled video is checked before it is written.
The same run, inputs and seed give the same sample. `--reconstruct` chains `world-model
reconstruct` (DIR/recon: refined depth and per-frame point clouds), mapping the relative depth to
metres with --near/--far (default: fitted from the normals). `--layout tesseract` also writes
DIR/tesseract/<id>.mp4 (+ .json sidecar with the instruction) in TesserAct's published layout,
which the `tesseract` source reads back.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from dataengine.api import InputError
from world_model.arg_bounds import MAX_FRAMES, MAX_SEED, MAX_STEPS
from world_model.outputs_guard import check_new_folder
from world_model.text_input import check_text

from . import batches
from . import modality_images as M
from .first_frame import DEFAULT_DEPTH_SCALE, frame_item, read_first_frame
from .output_checks import check_sampled
from .runs import load_pipeline, run_modalities
from .sample import Guidance
from world_model.common.text import prompt

FOV_DEG = 60.0   # a single image carries no intrinsics: K is assumed (and said so in the sample)


def first_frame(image: Path, depth: Path | None, normal: Path | None, size: tuple[int, int],
                depth_scale: float = DEFAULT_DEPTH_SCALE) -> dict:
    """The loader-like item of the first frame, resized to the run's size (first_frame.py reads
    and checks the files)."""
    return frame_item(read_first_frame(image, depth, normal, depth_scale), size, image.stem)


def check_request(instruction, embodiment, seed: int, frames: int | None, steps: int | None) -> None:
    """The API's arguments within the CLI's bounds (arg_bounds.py), before a model loads."""
    check_text(instruction, "instruction")
    check_text(embodiment, "embodiment")
    for name, value, low, high in (("seed", seed, 0, MAX_SEED), ("frames", frames, 1, MAX_FRAMES),
                                   ("steps", steps, 1, MAX_STEPS)):
        if value is not None and not (isinstance(value, int) and low <= value <= high):
            raise InputError(f"{name}: expected an integer from {low} to {high}, got {str(value)[:40]}")


def generate(run: Path, image: Path, instruction: str, out: Path, embodiment: str = "franka_panda",
             depth: Path | None = None, normal: Path | None = None, seed: int = 0,
             frames: int | None = None, steps: int | None = None, guidance: Guidance | None = None,
             layout: str = "dataset", depth_scale: float = DEFAULT_DEPTH_SCALE) -> Path:
    # Everything the user gave is checked before the model loads and before the work.
    check_request(instruction, embodiment, seed, frames, steps)
    check_new_folder(out, "--out")
    frame = read_first_frame(image, depth, normal, depth_scale)
    pipe = load_pipeline(run)                              # a run or a released folder
    cfg, ckpt = pipe.config, pipe.checkpoint
    if layout == "tesseract" and len(run_modalities(cfg)) < 3:
        raise InputError(f"--layout tesseract needs depth and normals; {run} predicts "
                         f"{', '.join(run_modalities(cfg))} only")
    H, W, F = cfg["height"], cfg["width"], frames or cfg["frames"]
    item = frame_item(frame, (H, W), image.stem)
    item.update(instruction=instruction, embodiment=embodiment)
    video = pipe.predict_item(item, prompt(instruction, embodiment), F, seed=seed, steps=steps,
                              guidance=guidance)                            # [F', 9, H, W]
    check_sampled(video[:, :3], item["rgb"], f"{run} ({ckpt.name})")
    episode = _episode(video, instruction, embodiment, image.stem, H, W, run_modalities(cfg))
    description = {"model": "tesseract_rgbdn", "run": str(run), "checkpoint": ckpt.name, "seed": seed,
                   "prompt": prompt(instruction, embodiment), "image": image.name,
                   "given": {"depth": depth is not None, "normal": normal is not None},
                   **({"depth_scale_m": depth_scale} if depth is not None else {})}
    from dataengine.api import write_episodes

    out = write_episodes([episode], out, "generated", seed=seed, description=description)
    _preview(out / "preview.mp4", episode.cameras[0])
    if layout == "tesseract":
        from dataengine.api import write_tesseract_episode

        write_tesseract_episode(out / "tesseract", episode)
    (out / "generation.json").write_text(json.dumps(description, indent=1, sort_keys=True))
    return out


def _episode(video: torch.Tensor, instruction: str, embodiment: str, name: str, H: int, W: int,
             modalities=batches.MODALITIES):
    from dataengine.api import CameraClip, Episode, intrinsics_from_fov

    rgb = M.image_to_rgb(video[None, :, :3])[0].permute(0, 2, 3, 1).numpy()
    rel = M.image_to_relative_depth(video[None, :, 3:6])[0, :, 0].numpy().astype(np.float32)
    normal = M.image_to_normals(video[None, :, 6:9])[0].permute(0, 2, 3, 1).numpy().astype(np.float32)
    T = rgb.shape[0]
    rel = rel if "depth" in modalities else None              # an RGB-only run predicts RGB only
    normal = normal if "normal" in modalities else None
    cam = CameraClip("generated", rgb, intrinsics_from_fov(W, H, FOV_DEG), np.tile(np.eye(4), (T, 1, 1)),
                     depth=rel, depth_kind="relative", normal=normal,
                     valid=None if rel is None else np.ones(rel.shape, bool),
                     provenance={m: {"name": "tesseract_rgbdn"} for m in modalities})
    safe = "".join(c if c.isalnum() or c in "-_" else "-" for c in name)[:40] or "image"
    return Episode(f"gen-{safe}", "generated", 0, 8.0, instruction, embodiment, [cam],
                   extra={"intrinsics": f"assumed: vertical fov_deg={FOV_DEG}"})


def _preview(path: Path, cam) -> None:
    """RGB | depth (near bright) | normals ((n + 1) / 2, OpenGL axes), side by side as TesserAct
    publishes its results (the `rgbdn_video` source reads it back);
    mp4v, OpenCV's own encoder."""
    import cv2

    from dataengine.api import normals_to_opengl, normals_to_rgb

    T, H, W = cam.rgb.shape[:3]
    panels = 1 + (cam.depth is not None) + (cam.normal is not None)     # an RGB-only run: RGB alone
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 8.0, (panels * W, H))
    for t in range(T):
        frame = [cam.rgb[t]]
        if cam.depth is not None:
            frame.append(np.repeat(((1 - cam.depth[t]) * 255).astype(np.uint8)[..., None], 3, axis=2))
        if cam.normal is not None:
            frame.append(normals_to_rgb(normals_to_opengl(cam.normal[t])))
        writer.write(cv2.cvtColor(np.concatenate(frame, axis=1), cv2.COLOR_RGB2BGR))
    writer.release()


def add_arguments(p: argparse.ArgumentParser) -> None:
    from world_model import arg_bounds as B

    p.add_argument("--image", required=True, type=Path, help="the first frame (PNG/JPEG, at most 4096 px a side)")
    p.add_argument("--instruction", required=True, type=B.text, help="what the robot should do")
    p.add_argument("--run", required=True, type=Path, help="a training run folder (world-model train), or a "
                   "released TesserAct / CogVideoX-5b-I2V folder with vae/, text_encoder/, tokenizer/ (pipeline.py)")
    p.add_argument("--out", required=True, type=Path, help="output dataset folder (new or empty)")
    p.add_argument("--embodiment", default="franka_panda", type=B.text, help="robot (the prompt's robot name)")
    p.add_argument("--depth", type=Path, help="first frame's depth: 8/16-bit PNG or .npy [H, W], value x "
                   "--depth-scale metres, 0 = invalid (as dataengine annotate's depth files)")
    p.add_argument("--depth-scale", type=B.metres, default=DEFAULT_DEPTH_SCALE,
                   help="metres per stored --depth unit (default 0.001: millimetres, annotate's default; "
                        "1 for a float .npy in metres)")
    p.add_argument("--normal", type=Path, help="first frame's normals: .npy [H, W, 3] or a (n + 1) / 2 PNG, "
                                               "OpenCV camera frame")
    p.add_argument("--seed", type=B.int_in(0, B.MAX_SEED), default=0, help=f"0 to {B.MAX_SEED}")
    p.add_argument("--layout", choices=["dataset", "tesseract"], default="dataset",
                   help="tesseract: also DIR/tesseract/<id>.mp4, TesserAct's RGB | depth | normals video")
    p.add_argument("--frames", type=B.int_in(1, B.MAX_FRAMES),
                   help=f"frames to generate, at most {B.MAX_FRAMES} (default: the run's)")
    p.add_argument("--steps", type=B.int_in(1, B.MAX_STEPS), help=f"sampling steps, at most {B.MAX_STEPS} "
                                                                    "(default 50)")
    p.add_argument("--no-guidance", action="store_true", help="one pass per step (s_text = s_image = 1)")
    p.add_argument("--reconstruct", action="store_true",
                   help="then run `world-model reconstruct` on the sample into DIR/recon (4D point clouds)")
    p.add_argument("--near", type=B.metres, help="with --reconstruct: metres of relative depth 0 (default: the "
                   "far/near ratio fitted from the generated normals, as `world-model reconstruct` does)")
    p.add_argument("--far", type=B.metres, help="with --reconstruct: metres of relative depth 1 (see --near)")


def run(args) -> int:
    for name in ("image", "depth", "normal"):
        path = getattr(args, name)
        if path is not None and not path.is_file():
            raise InputError(f"--{name} {path}: no such file")
    if args.near is not None and args.far is not None and args.near >= args.far:
        raise InputError(f"--near {args.near} must be less than --far {args.far}")
    guidance = Guidance(1.0, 1.0) if args.no_guidance else None      # None: the run's objective's
    out = generate(args.run, args.image, args.instruction, args.out, args.embodiment, args.depth,
                   args.normal, args.seed, args.frames, args.steps, guidance, args.layout, args.depth_scale)
    print(f"wrote {out} (one sample) and {out / 'preview.mp4'}"
          + (f"; TesserAct layout in {out / 'tesseract'}" if args.layout == "tesseract" else ""))
    if args.reconstruct:
        return _reconstruct(out, args.near, args.far)
    return 0


def _reconstruct(sample: Path, near: float | None, far: float | None) -> int:
    """`world-model reconstruct SAMPLE --out SAMPLE/recon`, called directly (not through the CLI:
    the CLI imports this module). The generated depth is relative: near/far say which metres its 0
    and 1 stand for; without them reconstruct fits the range from the normals (a fixed 0.5/2 m
    guess made generated arms jump deeper: issue 18)."""
    from world_model.reconstruct import run as reconstruct

    parser = argparse.ArgumentParser(prog="world-model reconstruct")
    reconstruct.add_arguments(parser)   # the verb's own defaults for every other option
    planes = [a for name, v in (("near", near), ("far", far)) if v is not None for a in (f"--{name}", str(v))]
    return reconstruct.run(parser.parse_args([str(sample), "--out", str(sample / "recon"), *planes]))
