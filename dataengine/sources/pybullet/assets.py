"""Files the simulator must read from disk: procedural textures and generated URDFs.

PyBullet loads textures and articulated bodies only from files, so we write them from Python into a
per-user cache folder, named by a hash of their content: the same content is written once, workers
never see half-written files (write to a temporary name, then rename), and nothing ships as package
data.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numpy as np

NUM_TEXTURES = 8              # the training patterns; indices NUM_TEXTURES.. are held out (perturb.py)
NUM_HELDOUT_TEXTURES = 8


def cache_dir() -> Path:
    d = Path(os.environ.get("DATAENGINE_PYBULLET_CACHE",
                            Path(tempfile.gettempdir()) / f"dataengine_pybullet_{os.getuid()}"))
    d.mkdir(parents=True, exist_ok=True)
    return d


def _write_once(name: str, data: bytes) -> str:
    path = cache_dir() / name
    if not path.exists():
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, path)
    return str(path)


def write_text(suffix: str, text: str) -> str:
    """Path of a cached file holding `text` (e.g. a URDF), named by its hash."""
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    return _write_once(f"{digest}{suffix}", text.encode())


def texture_path(index: int) -> str:
    """Path of procedural texture `index` (greyscale patterns; colour comes from rgba): the training
    patterns below NUM_TEXTURES, the held-out ones (perturbed scenes) from NUM_TEXTURES on."""
    import cv2

    index %= NUM_TEXTURES + NUM_HELDOUT_TEXTURES
    if index < NUM_TEXTURES:
        img, name = _texture(index), f"texture_{index}_v1.png"
    else:
        img, name = _heldout_texture(index - NUM_TEXTURES), f"texture_heldout_{index - NUM_TEXTURES}_v1.png"
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return _write_once(name, buf.tobytes())


def _texture(index: int, size: int = 128) -> np.ndarray:
    """Deterministic patterns: checkers, stripes, wood-like grain, noise (Colosseum-style variety)."""
    v, u = np.mgrid[0:size, 0:size] / size
    rng = np.random.default_rng(1000 + index)
    kind = index % 4
    cells = 4 + 2 * (index // 4)
    if kind == 0:
        g = ((np.floor(u * cells) + np.floor(v * cells)) % 2) * 0.5 + 0.5
    elif kind == 1:
        g = 0.75 + 0.25 * np.sign(np.sin(2 * np.pi * cells * (u + 0.3 * v)))
    elif kind == 2:
        g = 0.7 + 0.3 * np.sin(2 * np.pi * (cells * 3 * u + 0.8 * np.sin(6 * v)))
    else:
        g = 0.6 + 0.4 * rng.random((size, size))
    img = np.clip(g * 255, 0, 255).astype(np.uint8)
    return np.repeat(img[..., None], 3, axis=-1)


def _heldout_texture(index: int, size: int = 128) -> np.ndarray:
    """Patterns none of _texture's kinds make: dots, rings, diagonal checkers, bricks."""
    v, u = np.mgrid[0:size, 0:size] / size
    kind, cells = index % 4, 5 + 3 * (index // 4)
    fu, fv = (u * cells) % 1 - 0.5, (v * cells) % 1 - 0.5
    if kind == 0:
        g = np.where(fu**2 + fv**2 < 0.09, 0.45, 1.0)
    elif kind == 1:
        g = 0.7 + 0.3 * np.sign(np.sin(2 * np.pi * cells * np.hypot(u - 0.5, v - 0.5)))
    elif kind == 2:
        g = ((np.floor((u + v) * cells) + np.floor((u - v) * cells)) % 2) * 0.45 + 0.55
    else:
        row = np.floor(v * cells)
        mortar = ((v * cells) % 1 < 0.12) | (((u * cells / 2 + 0.5 * (row % 2)) % 1) < 0.06)
        g = np.where(mortar, 0.5, 0.95)
    img = np.clip(g * 255, 0, 255).astype(np.uint8)
    return np.repeat(img[..., None], 3, axis=-1)
