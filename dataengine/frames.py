"""Frame selection and resize/crop for loaded clips (pure functions over decoded numpy arrays)."""

from __future__ import annotations

import cv2
import numpy as np

from .errors import FormatError
from .geometry import crop_intrinsics, scale_intrinsics
from .modalities import ARRAYS


def select_frames(meta: dict, num_frames, clip_len, stride, clip_start, keyframes_only, seed,
                  where: str) -> np.ndarray:
    """Indices of the frames to return.

    num_frames=N: N evenly spaced frames over the whole clip (the paper's 49; frames repeat when the
    clip is shorter). keyframes_only: the stored keyframes. clip_len=L: L frames `stride` apart,
    from frame 0 (clip_start="first") or a start drawn from `seed` ("random").
    """
    T = int(meta["num_frames"])
    if keyframes_only:
        idx = np.asarray(meta.get("keyframes") or [], dtype=np.int64)
        if idx.size == 0:
            raise FormatError(f"{where}: keyframes_only asked but the sample stores no keyframes")
        return idx
    if num_frames is not None:
        return np.rint(np.linspace(0, T - 1, num_frames)).astype(np.int64)
    if clip_len is None:
        return np.arange(0, T, stride, dtype=np.int64)
    span = (clip_len - 1) * stride + 1
    if span > T:
        raise FormatError(f"{where}: clip of {T} frames is shorter than clip_len={clip_len} "
                          f"x frame_stride={stride} ({span} frames)")
    start = 0 if clip_start == "first" else int(np.random.default_rng(seed).integers(T - span + 1))
    return start + stride * np.arange(clip_len, dtype=np.int64)


def apply_resize_crop(out: dict, idx: np.ndarray, resize, crop) -> dict:
    """Select frames, then resize to `resize`=(H, W) and centre-crop to `crop`=(H, W); K follows."""
    K = np.asarray(out["meta"]["K"], dtype=np.float64)
    res = {"meta": out["meta"]}
    whole = len(idx) == int(out["meta"]["num_frames"]) and np.array_equal(idx, np.arange(len(idx)))
    for name in ARRAYS:
        if name in out:
            res[name] = out[name] if whole else out[name][idx]  # fancy indexing copies: avoid it
    if resize is not None:
        H, W = next(v for k, v in res.items() if k != "meta").shape[1:3]
        h, w = resize
        for name in list(res):
            if name != "meta":
                res[name] = _resize(name, res[name], h, w)
        for name in ("flow", "flow_backward"):
            if name in res:
                res[name] = res[name] * np.array([w / W, h / H], np.float32)
        K = scale_intrinsics(K, w / W, h / H)
    if crop is not None:
        H, W = next(v for k, v in res.items() if k != "meta").shape[1:3]
        h, w = crop
        if h > H or w > W:
            raise FormatError(f"crop {crop} is larger than the frames ({H}, {W})")
        top, left = (H - h) // 2, (W - w) // 2
        for name in list(res):
            if name != "meta":
                res[name] = res[name][:, top:top + h, left:left + w]
        K = crop_intrinsics(K, left, top)
    res["K"] = K
    return res


def _resize(name: str, frames: np.ndarray, h: int, w: int) -> np.ndarray:
    # Geometry is resized by nearest neighbour: averaging depth across an object boundary invents
    # points floating between foreground and background.
    interp = cv2.INTER_AREA if name == "rgb" else cv2.INTER_NEAREST
    src = frames.astype(np.uint8) if frames.dtype == bool else frames
    out = np.stack([cv2.resize(f, (w, h), interpolation=interp) for f in src])
    if frames.dtype == bool:
        out = out.astype(bool)
    if name == "normal":
        n = np.linalg.norm(out, axis=-1, keepdims=True)
        out = np.where(n > 0.5, out / np.maximum(n, 1e-12), 0).astype(np.float32)
    return out
