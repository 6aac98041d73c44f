"""Depth and normals that come with the frames (bring your own geometry): per-frame files in a
subfolder of a frame folder, matched to the colour frames by file stem, converted to the project's
conventions (contracts.md) and described for provenance.

Depth files: single-channel 8/16-bit PNG, float TIFF or `.npy` [H, W]. Metric depth is stored
value x `depth_scale` metres (0 = invalid). Relative and disparity depth are affine-invariant:
integer images are read over their full range (8-bit / 255, 16-bit / 65535) and float files as
they are; `depth_invert` reads relative images stored as 1 - relative (near bright, as
TesserAct shows depth); `depth_to_metric` [scale, shift], when known, makes metric depth of them.

Normal files: 3-channel 8/16-bit PNG holding (n + 1) / 2 per axis (R = x, G = y, B = z), or
`.npy` [H, W, 3] unit vectors; `normal_convention` names their axes: `opencv` (x right, y down,
z forward: facing normals have z < 0) or `opengl` (x right, y up, z towards the viewer).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..codecs import npy_header
from ..errors import InputError
from ..geometry import normals_from_opengl
from ..image_header import read_image
from ..limits import MAX_IMAGE_SIDE
from .inputs import IMAGE_EXTENSIONS

GEOMETRY_EXTENSIONS = (*IMAGE_EXTENSIONS, ".npy")
MIN_NORMAL = 0.5        # decoded vectors shorter than this are "no normal" (black pixels)
MAX_FACING_AWAY = 0.5   # more normals than this facing away from the camera: the convention is wrong


def match_files(folder: Path, colour: list[Path], where: str, what: str) -> dict[str, Path]:
    """Stem -> file of `folder` for every colour frame; errors name the folder and the frame."""
    if not folder.is_dir():
        raise InputError(f"{where}: no {what} folder {folder.name}/ beside the colour frames")
    by_stem: dict[str, Path] = {}
    for f in sorted(folder.iterdir()):
        if f.is_file() and f.suffix.lower() in GEOMETRY_EXTENSIONS:
            if f.stem in by_stem:
                raise InputError(f"{where}/{folder.name}/: two {what} files for frame {f.stem!r} "
                                 f"({by_stem[f.stem].name}, {f.name})")
            by_stem[f.stem] = f
    missing = [c.name for c in colour if c.stem not in by_stem]
    if missing:
        raise InputError(f"{where}/{folder.name}/: {len(by_stem)} {what} files for {len(colour)} colour "
                         f"frames; frame {missing[0]} has no {what} file (same stem expected)"
                         + (f" ({len(missing)} frames lack one)" if len(missing) > 1 else ""))
    extra = sorted(set(by_stem) - {c.stem for c in colour})
    if extra:
        raise InputError(f"{where}/{folder.name}/: {len(extra)} {what} files match no colour frame "
                         f"(first: {by_stem[extra[0]].name}); expected one per colour frame")
    return by_stem


def read_array(f: Path, where: str, channels: int) -> np.ndarray:
    """The file's values: [H, W] (channels 1) or [H, W, 3] RGB order (channels 3), dtype as stored."""
    shape_text, label = ("[H, W]", "depth") if channels == 1 else ("[H, W, 3]", "normal")
    if f.suffix.lower() == ".npy":
        try:
            with open(f, "rb") as fh:
                shape, _ = npy_header(fh.read(1 << 16))   # the shape, before the array is allocated
            # the whole shape: a third axis of 10^10 would pass a check of the first two
            if len(shape) != (2 if channels == 1 else 3) or shape[2:] not in ((), (3,)) \
                    or min(shape) < 1 or max(shape[:2]) > MAX_IMAGE_SIDE:
                raise InputError(f"{where}: {label} array is {list(shape)}, expected {shape_text} with "
                                 f"sides of at most {MAX_IMAGE_SIDE}")
            arr = np.load(f, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise InputError(f"{where}: not a readable .npy file ({exc})") from exc
    else:
        arr = read_image(f, cv2.IMREAD_UNCHANGED, where)
        if arr is None:
            raise InputError(f"{where}: not a readable image")
        if arr.ndim == 3 and arr.shape[2] in (3, 4):
            arr = cv2.cvtColor(arr[..., :3], cv2.COLOR_BGR2RGB)
    if (channels == 1 and arr.ndim != 2) or (channels == 3 and (arr.ndim != 3 or arr.shape[2] != 3)):
        raise InputError(f"{where}: expected {'single-channel' if channels == 1 else '3-channel'} {label} "
                         f"{shape_text}, got shape {list(arr.shape)}")
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise InputError(f"{where}: values of type {arr.dtype}, expected integers or floats")
    return arr


def unit_range(arr: np.ndarray) -> np.ndarray:
    """Integer images over their full range to [0, 1]; floats as they are."""
    if np.issubdtype(arr.dtype, np.integer):
        return arr.astype(np.float32) / float(np.iinfo(arr.dtype).max)
    return arr.astype(np.float32)


def depth_values(arr: np.ndarray, kind: str, scale_m: float, invert: bool, to_metric, where: str
                 ) -> np.ndarray:
    """One frame's stored values -> float32 depth of the kind stored (metric when `to_metric`).
    NaN, inf and (metric) negative values are an InputError naming the file and frame: a given
    depth marks "no measurement" with 0, never with a value the stored data would have to hide."""
    _check_depth_values(arr, kind, where)
    if kind == "metric":
        metres = arr.astype(np.float32) * np.float32(scale_m)
        if not np.isfinite(metres).all():
            raise InputError(f"{where}: depth x depth_scale {scale_m:g} overflows float32 (up to "
                             f"{float(arr.max()):.4g} stored); expected metres")
        return metres
    v = unit_range(arr)
    if kind == "relative":
        finite = v[np.isfinite(v)]
        if finite.size and (finite.min() < -1e-6 or finite.max() > 1 + 1e-6):
            raise InputError(f"{where}: relative depth spans [{finite.min():.4g}, {finite.max():.4g}], "
                             f"expected [0, 1] (0 = near); use depth_kind disparity or metric for "
                             f"other values")
        v = 1.0 - v if invert else v
    if to_metric is None:
        return v
    scale, shift = to_metric
    m = scale * v + shift
    if kind == "disparity":
        m = np.where(m > 0, 1.0 / np.where(m > 0, m, 1.0), 0.0)
    return np.where(np.isfinite(m) & (m > 0), m, 0.0).astype(np.float32)


def _check_depth_values(arr: np.ndarray, kind: str, where: str) -> None:
    if np.issubdtype(arr.dtype, np.unsignedinteger):
        return                                          # PNG depth: finite and >= 0 by construction
    bad = ~np.isfinite(arr) | ((arr < 0) if kind == "metric" else False)
    if bad.any():
        r, c = (int(i[0]) for i in np.nonzero(bad))
        what = "NaN, inf or negative" if kind == "metric" else "NaN or inf"
        zero = "0 marks no measurement" if kind == "metric" else "every pixel needs a finite value"
        raise InputError(f"{where}: {int(bad.sum())} of {bad.size} depth values are {what} (first at "
                         f"row {r}, column {c}: {float(arr[r, c])}); expected finite values ({zero})")


def normal_vectors(arr: np.ndarray, convention: str, where: str) -> np.ndarray:
    """One frame's stored normals -> [H, W, 3] float32 unit vectors, OpenCV axes, 0 = none."""
    n = unit_range(arr) * 2.0 - 1.0 if np.issubdtype(arr.dtype, np.integer) else arr.astype(np.float32)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    ok = np.isfinite(norm) & (norm > MIN_NORMAL)
    n = np.where(ok, n / np.where(ok, norm, 1.0), 0.0).astype(np.float32)
    if convention == "opengl":
        n = normals_from_opengl(n)
    z = n[..., 2][ok[..., 0]]
    if z.size and np.mean(z > 0) > MAX_FACING_AWAY:
        other = "opencv" if convention == "opengl" else "opengl"
        raise InputError(f"{where}: {np.mean(z > 0):.0%} of the normals face away from the camera "
                         f"read as {convention} axes; are they {other} (normal_convention: {other})?")
    return n


def depth_note(kind: str, invert: bool, to_metric) -> dict:
    """What the stored depth was and what it became, for provenance."""
    note: dict = {"kind": kind}
    if invert:
        note["stored_as"] = "1 - relative (near bright)"
    if to_metric is not None:
        note["to_metric"] = {"scale": to_metric[0], "shift": to_metric[1],
                             "map": "1 / (scale * d + shift)" if kind == "disparity" else "scale * d + shift"}
    return note
