"""`dataengine annotate PATH... --out DIR`: a dataset straight from video files, frame folders and
MCAP logs, without writing a recipe. It writes the recipe it means (kept as DIR/recipe.yaml) and
builds it through exactly the pipeline `dataengine build` uses.

Defaults (docs/real_videos.md): no resampling or resize; depth from the log where it has depth
(sensor pass-through, skipped where there is none); normals from that metric depth; DIS optical
flow; bad input stops the build with exit status 2 unless `--on-error skip`. At the end it prints,
per modality, how many episodes got it and from where, and how to get what was skipped
(annotators/report.py). Frame folders may bring their own depth and normals (`--depth-folder`,
`--normals-folder`); `--layout tesseract` reads TesserAct's side-by-side RGB-DN videos.

`--num-frames`, `--resize` and `--crop` are bounded while the command line is parsed (exit 2,
before any input is looked at) by the recipe limits in dataengine/limits.py; the recipe it makes
then goes through the same validation as a recipe file.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

from . import safe_yaml
from .errors import InputError
from .limits import MAX_FRAMES, MAX_IMAGE_SIDE, bounded_int
from .sources.inputs import IMAGE_EXTENSIONS, MCAP_EXTENSIONS, VIDEO_EXTENSIONS

NONE = "none"
DEFAULT_ESTIMATORS = {"depth": "sensor", "normals": "from_depth", "flow": "opencv_dis"}
MCAP_OPTIONS = ("color_topic", "depth_topic", "camera_info_topic", "joint_states_topic",
                "instruction_topic", "marker_topic", "split", "gap_s")
FRAME_OPTIONS = ("num_frames", "fps", "resize", "crop", "fov_deg")
# frame folders: command-line option -> frame_folder parameter (bring your own depth and normals)
GEOMETRY_OPTIONS = (("frames_fps", "source_fps"), ("depth_folder", "depth_subfolder"),
                    ("depth_kind", "depth_kind"), ("depth_scale", "depth_scale"),
                    ("depth_invert", "depth_invert"), ("normals_folder", "normal_subfolder"),
                    ("normals_convention", "normal_convention"))


def classify_inputs(paths: list[str]) -> dict[str, list[str]]:
    """Source type -> input paths: video files, MCAP logs and frame folders (a folder may hold
    any mix of them); anything else is an InputError naming it."""
    found: dict[str, list[str]] = {"video": [], "mcap": [], "frame_folder": []}
    for raw in paths:
        p = Path(raw)
        if not p.exists():
            raise InputError(f"{raw}: no such file or folder")
        if p.is_file():
            kind = _file_kind(p)
            if kind is None:
                raise InputError(f"{raw}: not a video ({', '.join(VIDEO_EXTENSIONS)}), MCAP log or "
                                 f"frame folder")
            found[kind].append(_portable(raw))
            continue
        kinds = _folder_kinds(p)
        if not kinds:
            raise InputError(f"{raw}: holds no videos, MCAP logs or image frames")
        for kind in kinds:
            found[kind].append(_portable(raw))
    return {k: v for k, v in found.items() if v}


def _file_kind(p: Path) -> str | None:
    ext = p.suffix.lower()
    return "video" if ext in VIDEO_EXTENSIONS else "mcap" if ext in MCAP_EXTENSIONS else None


def _folder_kinds(folder: Path) -> list[str]:
    kinds = set()
    for f in [folder, *folder.rglob("*")]:
        if f.is_file():
            kind = _file_kind(f)
            if kind:
                kinds.add(kind)
            elif f.suffix.lower() in IMAGE_EXTENSIONS:
                kinds.add("frame_folder")
    return sorted(kinds)


def _portable(path: str) -> str:
    """Relative to the working directory when below it: sample provenance stores source params,
    and samples should not carry absolute paths."""
    absolute = Path(path).resolve()
    try:
        return absolute.relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return str(absolute)


def make_recipe(args) -> dict[str, Any]:
    """The recipe `annotate` builds, from its parsed command-line arguments."""
    sources = []
    for kind, paths in classify_inputs(args.paths).items():
        params = _source_params(kind, args)
        params["paths"] = paths
        type_name = "tesseract" if kind == "video" and args.layout == "tesseract" else kind
        sources.append({"name": {"video": "videos", "mcap": "logs", "frame_folder": "frames"}[kind],
                        "type": type_name, "params": params})
    recipe = {"name": _recipe_name(args), "seed": 0, "sources": sources,
              "annotators": _annotators(args), "executor": {"workers": args.workers},
              "on_error": args.on_error, "shards": {"episodes_per_task": args.episodes_per_task}}
    if args.h264:
        recipe["encoding"] = {"rgb": "h264"}
    return recipe


def _source_params(kind: str, args) -> dict[str, Any]:
    params: dict[str, Any] = {}
    for key in ("instruction", "embodiment", "instruction_file"):
        if getattr(args, key) is not None:
            params[key] = getattr(args, key)
    for key in FRAME_OPTIONS:
        if getattr(args, key) is not None:
            params[key] = list(getattr(args, key)) if key in ("resize", "crop") else getattr(args, key)
    if kind == "mcap":
        params.update({k: getattr(args, k) for k in MCAP_OPTIONS if getattr(args, k) is not None})
    if kind == "frame_folder":
        for opt, key in GEOMETRY_OPTIONS:
            if getattr(args, opt) is not None:
                params[key] = getattr(args, opt)
    return params


def _annotators(args) -> list[dict[str, Any]]:
    out = []
    settings = _parse_settings(args.set or [])
    for family in ("depth", "normals", "flow"):
        chosen = getattr(args, family)
        name = chosen or DEFAULT_ESTIMATORS[family]
        if name == NONE:
            continue
        params: dict[str, Any] = {"estimator": name, "params": settings.get(family, {})}
        # Defaults adapt to the input (no sensor depth: no depth, hence no normals); a name the
        # user chose must work or fail loudly.
        params["if_missing"] = "skip" if chosen is None else "error"
        if args.device and _accepts(family, name, "device"):
            params["params"] = {"device": args.device, **params["params"]}
        if args.cache_dir:
            params["cache_dir"] = args.cache_dir
        out.append({"type": family, "params": params})
    return out


def _accepts(family: str, name: str, field: str) -> bool:
    from .estimators.base import estimator_class

    return field in estimator_class(family, name).Params.model_fields


def _parse_settings(items: list[str]) -> dict[str, dict[str, Any]]:
    """`--set depth.weights=/models/da` -> {"depth": {"weights": "/models/da"}} (YAML values)."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        m = re.match(r"^(depth|normals|flow)\.([A-Za-z_][A-Za-z0-9_]*)=(.*)$", item)
        if not m:
            raise InputError(f"--set {item!r}: expected FAMILY.KEY=VALUE with FAMILY one of "
                             f"depth, normals, flow")
        # the recipe loader's YAML: an alias bomb or a duplicate key in a value is bad input too
        value = safe_yaml.load(m.group(3), f"--set {m.group(1)}.{m.group(2)}")
        out.setdefault(m.group(1), {})[m.group(2)] = value
    return out


def _recipe_name(args) -> str:
    if args.name:
        return args.name
    name = re.sub(r"[^a-z0-9_]+", "_", Path(args.out).name.lower()).strip("_")
    return name if name and name[0].isalnum() else "annotated"


def run_annotate(args) -> int:
    from .build import build
    from .recipe import parse_recipe

    recipe = parse_recipe(make_recipe(args), "<dataengine annotate>")
    if args.print_recipe:
        print(recipe.to_yaml(), end="")
        return 0
    summary = build(recipe, args.out, overwrite=args.overwrite, progress=not args.quiet)
    print(summary.text())
    from .annotators.report import modality_lines

    for line in modality_lines(summary.root, recipe):   # what each modality got, and what was skipped
        print(f"  {line}")
    return 0


def add_arguments(p) -> None:
    """The `annotate` subcommand's options (cli.py keeps the parser thin and calls run_annotate)."""
    p.add_argument("paths", nargs="+", metavar="PATH", help="video files, frame folders, MCAP logs "
                   "or folders holding them")
    p.add_argument("--out", required=True, help="output dataset folder")
    p.add_argument("--depth", help=f"depth estimator (default: sensor depth where the log has it; "
                   f"{NONE}: no depth)")
    p.add_argument("--normals", help=f"normal estimator (default: from_depth where depth is metric; "
                   f"{NONE})")
    p.add_argument("--flow", help=f"flow estimator (default: opencv_dis; {NONE})")
    p.add_argument("--set", action="append", metavar="FAMILY.KEY=VALUE",
                   help="estimator parameter, e.g. depth.weights=/models/depth-anything (repeatable)")
    p.add_argument("--device", help="device for model-backed estimators (cpu, cuda, cuda:1)")
    p.add_argument("--cache-dir", help="estimator result cache (default $DATAENGINE_CACHE or "
                   "~/.cache/tesseract-dataengine)")
    p.add_argument("--instruction", help="instruction text for every episode (or the fallback)")
    p.add_argument("--instruction-file", help="'sidecar' or a CSV/JSONL index (columns file, "
                   "instruction[, embodiment, episode])")
    p.add_argument("--embodiment", help="robot name, appended to the prompt")
    p.add_argument("--num-frames", type=bounded_int(1, MAX_FRAMES, "a frame count"),
                   help=f"N evenly spaced frames per episode (paper: 49; at most {MAX_FRAMES})")
    p.add_argument("--fps", type=float, help="resample to this frame rate instead")
    side = bounded_int(8, MAX_IMAGE_SIDE, "an image side in pixels")
    p.add_argument("--resize", type=side, nargs=2, metavar=("H", "W"),
                   help=f"exact resize (sides 8 to {MAX_IMAGE_SIDE})")
    p.add_argument("--crop", type=side, nargs=2, metavar=("H", "W"), help="centre crop after resize")
    p.add_argument("--fov-deg", type=float, help="vertical field of view assumed without camera info")
    p.add_argument("--frames-fps", type=float, help="capture rate of frame folders (default 10)")
    p.add_argument("--layout", choices=["rgb", "tesseract"], default="rgb",
                   help="videos: plain RGB, or TesserAct's side-by-side RGB | depth | normals")
    p.add_argument("--depth-folder", metavar="NAME", help="frame folders: subfolder with per-frame depth")
    p.add_argument("--depth-kind", choices=["metric", "relative", "disparity"],
                   help="what --depth-folder holds (default metric)")
    p.add_argument("--depth-scale", type=float, help="metric depth: metres per stored unit, for every "
                   "file type (default 0.001: millimetres, float .npy/TIFF files too; 1 for files in "
                   "metres, as `world-model generate --depth` reads float .npy)")
    p.add_argument("--depth-invert", action="store_true", default=None,
                   help="relative depth stored as 1 - relative (near bright)")
    p.add_argument("--normals-folder", metavar="NAME", help="frame folders: subfolder with per-frame normals")
    p.add_argument("--normals-convention", choices=["opencv", "opengl"],
                   help="axes of --normals-folder images (default opencv)")
    for opt in MCAP_OPTIONS:
        kind = float if opt == "gap_s" else str
        p.add_argument("--" + opt.replace("_", "-"), type=kind, help=f"MCAP logs: {opt}")
    p.add_argument("--on-error", choices=["stop", "skip"], default="stop",
                   help="bad input: stop (exit 2) or skip the episode and count it")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    p.add_argument("--episodes-per-task", type=int, default=4)
    p.add_argument("--h264", action="store_true", help="store RGB as H.264 (smaller)")
    p.add_argument("--name", help="dataset name (default: from --out)")
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--print-recipe", action="store_true", help="print the recipe and stop")
    p.add_argument("--quiet", action="store_true")
