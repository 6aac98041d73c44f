"""The one table of modalities: what each is, where it lives in a CameraClip and a sample, how it is
encoded and decoded. The format (format.py), frame selection (frames.py), the pipeline's counters,
verify, the episode checks and the loader's tensor conversion all read this table; adding a
modality is one `Modality(...)` entry plus its encode/decode pair.

Arrays are channel-last: a map is [T,H,W], a C-channel field [T,H,W,C] (the loader returns them
channel-first). `arrays` names what decoding yields: depth also yields `depth_valid`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from . import codecs, stats


@dataclass(frozen=True)
class Modality:
    name: str                    # the loader's key and the key in meta["members"]
    channels: int                # 0: a [T,H,W] map; C: a [T,H,W,C] field
    dtype: Any                   # dtype of the decoded array
    decoded_bytes: int           # bytes per pixel and frame that decoding allocates
    encode: Callable             # (members, meta, cam, enc, stats_out) -> None; cam.<name> is set
    decode: Callable             # (data, member name, meta, T, (H, W)) -> {array name: array}
    arrays: tuple[str, ...] = ()  # decoded arrays (default: just `name`)

    @property
    def outputs(self) -> tuple[str, ...]:
        return self.arrays or (self.name,)

    def shape(self, T: int, H: int, W: int) -> tuple[int, ...]:
        return (T, H, W, self.channels) if self.channels else (T, H, W)


# -- encoders: add members and their meta description for one modality of one camera ------------

def _encode_rgb(members, meta, cam, enc, _stats) -> None:
    if enc.rgb == "h264":
        members["rgb.mp4"] = codecs.encode_h264(cam.rgb, meta["fps"], enc.h264_crf)
        meta["members"]["rgb"] = "rgb.mp4"
    else:
        members["rgb.png"] = codecs.encode_png(cam.rgb, enc.png_level)
        meta["members"]["rgb"] = "rgb.png"


def _encode_depth(members, meta, cam, enc, stats_out) -> None:
    # Without a mask, 0 marks invalid metric depth only: relative depth's 0 is its nearest value.
    if cam.valid is not None:
        valid = cam.valid & np.isfinite(cam.depth)
    else:
        valid = (cam.depth > 0) if cam.depth_kind == "metric" else np.isfinite(cam.depth)
    quant = codecs.depth_quantisation(cam.depth, valid, cam.depth_kind) if enc.depth == "png16" else None
    info = {"kind": cam.depth_kind, "unit": "m" if cam.depth_kind == "metric" else "1"}
    if quant is None:
        members["depth.npy"] = codecs.encode_npy(np.where(valid, cam.depth, 0).astype(np.float32))
        meta["members"]["depth"] = "depth.npy"
        info["encoding"] = "npy"
        if stats_out is not None:
            stats_out.update(stats.depth_stats(cam.depth, valid, cam.depth_kind))
    else:
        levels = codecs.depth_levels(cam.depth, valid, *quant)
        members["depth.png"] = codecs.encode_png(levels)
        meta["members"]["depth"] = "depth.png"
        info.update(encoding="png16", offset=quant[0], step=quant[1])
        if stats_out is not None:
            stats_out.update(stats.depth_stats_from_levels(codecs.level_counts(levels), *quant,
                                                           cam.depth_kind))
    meta["depth"] = info


def _encode_normal(members, meta, cam, enc, _stats) -> None:
    if enc.normal == "npy":
        members["normal.npy"] = codecs.encode_npy(cam.normal.astype(np.float32))
        meta["members"]["normal"] = "normal.npy"
    else:
        members["normal.png"] = codecs.encode_normal_png(cam.normal)
        meta["members"]["normal"] = "normal.png"
    meta["normal"] = {"frame": "camera_opencv", "facing": "camera", "encoding": enc.normal}


def _encode_segmentation(members, meta, cam, enc, _stats) -> None:
    members["seg.png"] = codecs.encode_png(cam.segmentation.astype(np.uint16), enc.png_level,
                                           strategy=codecs.STRATEGY_RLE)
    meta["members"]["segmentation"] = "seg.png"
    meta["segmentation"] = {"labels": {str(k): v for k, v in cam.segmentation_labels.items()}}


def _encode_valid(members, meta, cam, enc, _stats) -> None:
    # Stored only where it says more than depth > 0 (then the depth member already tells it).
    if cam.depth is None or not np.array_equal(cam.valid, cam.depth > 0):
        members["valid.png"] = codecs.encode_png(cam.valid.astype(np.uint8) * 255, enc.png_level)
        meta["members"]["valid"] = "valid.png"


def _flow_encoder(stem: str, description: tuple[str, str]):
    """Forward or backward flow: a 16-bit PNG when asked for and the values fit, float32 npy
    otherwise; the encoding per member and the step go in meta["flow"]."""
    key, text = description

    def encode(members, meta, cam, enc, _stats) -> None:
        name = "flow" if stem == "flow" else "flow_backward"
        flow = getattr(cam, name)
        if name == "flow":
            meta["flow"] = {"unit": "px", key: text}
        else:
            meta.setdefault("flow", {"unit": "px"})[key] = text
        info = meta["flow"]
        if enc.flow == "png16" and codecs.flow_fits_png16(flow):
            members[f"{stem}.png"] = codecs.encode_flow_png(flow)
            info["step_px"] = codecs.FLOW_STEP_PX
            encoding = "png16"
        else:
            members[f"{stem}.npy"] = codecs.encode_npy(flow.astype(np.float32))
            encoding = "npy"
        meta["members"][name] = f"{stem}.{'png' if encoding == 'png16' else 'npy'}"
        info.setdefault("encoding", {})[name] = encoding
    return encode


def _encode_flow_valid(members, meta, cam, enc, _stats) -> None:
    members["flow_valid.png"] = codecs.encode_png(cam.flow_valid.astype(np.uint8) * 255, enc.png_level)
    meta["members"]["flow_valid"] = "flow_valid.png"
    meta.setdefault("flow", {"unit": "px"})["valid"] = (
        "forward flow trusted: fwd-bwd check (estimated) or visible at t+1 (exact)")


# -- decoders: every array's shape is fixed by the checked meta and compared with the member's
#    header before anything is allocated (codecs) ------------------------------------------------

def _decode_rgb(data, name, meta, T, hw):
    return {"rgb": codecs.decode_h264(data, T, hw) if name.endswith(".mp4") else
            codecs.decode_png(data, T, 3, np.uint8, hw)}


def _decode_depth(data, name, meta, T, hw):
    if name.endswith(".npy"):
        return {"depth": codecs.decode_npy(data, (T, *hw), np.float32)}
    info = meta["depth"]
    depth, valid = codecs.decode_depth_png(data, T, float(info["offset"]), float(info["step"]), hw)
    return {"depth": depth, "depth_valid": valid}


def _decode_normal(data, name, meta, T, hw):
    return {"normal": codecs.decode_npy(data, (T, *hw, 3), np.float32) if name.endswith(".npy")
            else codecs.decode_normal_png(data, T, hw)}


def _decode_segmentation(data, name, meta, T, hw):
    return {"segmentation": codecs.decode_png(data, T, 1, np.uint16, hw).astype(np.int32)}


def _mask_decoder(key: str):
    def decode(data, name, meta, T, hw):
        return {key: codecs.decode_png(data, T, 1, np.uint8, hw) > 0}
    return decode


def _flow_decoder(key: str):
    def decode(data, name, meta, T, hw):
        return {key: codecs.decode_npy(data, (T, *hw, 2), np.float32) if name.endswith(".npy")
                else codecs.decode_flow_png(data, T, float(meta["flow"]["step_px"]), hw)}
    return decode


# Order is the order of encoding and decoding (meta.json and tar members are sorted when written,
# so it does not change a stored byte).
TABLE: tuple[Modality, ...] = (
    Modality("rgb", 3, np.uint8, 3, _encode_rgb, _decode_rgb),
    Modality("depth", 0, np.float32, 5, _encode_depth, _decode_depth, ("depth", "depth_valid")),
    Modality("normal", 3, np.float32, 12, _encode_normal, _decode_normal),
    Modality("segmentation", 0, np.int32, 4, _encode_segmentation, _decode_segmentation),
    Modality("valid", 0, np.bool_, 1, _encode_valid, _mask_decoder("valid")),
    Modality("flow", 2, np.float32, 8, _flow_encoder("flow", ("direction", "forward t->t+1, last frame zero")),
             _flow_decoder("flow")),
    Modality("flow_backward", 2, np.float32, 8,
             _flow_encoder("flow_bwd", ("backward", "t->t-1, first frame zero")), _flow_decoder("flow_backward")),
    Modality("flow_valid", 0, np.bool_, 1, _encode_flow_valid, _mask_decoder("flow_valid")),
)
BY_NAME = {m.name: m for m in TABLE}
NAMES = tuple(m.name for m in TABLE)
ARRAYS = tuple(a for m in TABLE for a in m.outputs)     # every array a decoded sample may hold
