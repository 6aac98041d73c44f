"""The shared DiLiGenT normal-integration data (../shared/benchmarks/diligent relative to the repo).

Set TESSERACT_SHARED to point elsewhere. Normals are converted to the project's OpenCV convention.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from dataengine.api import normals_from_opengl

OBJECTS = ("bear", "buddha", "cat", "cow", "goblet", "harvest", "pot1", "pot2", "reading")
REPO_ROOT = Path(__file__).resolve().parents[2]


def shared_dir() -> Path:
    """The shared folder: $TESSERACT_SHARED, else ../shared beside the repo root."""
    env = os.environ.get("TESSERACT_SHARED")
    return Path(env) if env else REPO_ROOT.parent / "shared"


def diligent_dir(required: bool = True) -> Path | None:
    path = shared_dir() / "benchmarks" / "diligent"
    if path.is_dir():
        return path
    if required:
        raise FileNotFoundError(f"DiLiGenT data not found at {path}: set TESSERACT_SHARED to the "
                                "folder holding benchmarks/diligent/")
    return None


@dataclass
class DiligentObject:
    name: str
    normal: np.ndarray          # [H,W,3] float64 OpenCV camera frame, facing the camera
    mask: np.ndarray            # [H,W] bool
    K: np.ndarray               # [3,3]
    depth_gt: np.ndarray        # [H,W] float64 mm, NaN outside


def load_object(name: str, root: Path | None = None) -> DiligentObject:
    folder = (root or diligent_dir()) / name
    png = cv2.imread(str(folder / "normal_map.png"), cv2.IMREAD_UNCHANGED)
    if png is None:
        raise FileNotFoundError(f"cannot read {folder / 'normal_map.png'}")
    n_gl = png[..., ::-1].astype(np.float64) / 65535.0 * 2.0 - 1.0  # BGR -> RGB, then to [-1, 1]
    n_gl /= np.maximum(np.linalg.norm(n_gl, axis=-1, keepdims=True), 1e-12)
    mask = cv2.imread(str(folder / "mask.png"), cv2.IMREAD_UNCHANGED)
    if mask.ndim == 3:
        mask = mask[..., 0]
    K = np.loadtxt(folder / "K.txt")
    depth = np.load(folder / "depth_gt.npz")["depth_gt"].astype(np.float64)
    return DiligentObject(name, normals_from_opengl(n_gl), mask > 0, K, depth)
