"""The sample format (docs/format.md is the reference): one WebDataset sample = one clip of one camera.

Members of a sample with key KEY (a tar member is KEY.<member>):
  meta.json     metadata (always); names the other members under "members"
  rgb.png|rgb.mp4   uint8 RGB, tall PNG or H.264
  depth.png|depth.npy   16-bit quantised (offset/step in meta) or float32
  normal.png    16-bit, camera-frame unit normals
  seg.png       16-bit instance ids, labels in meta
  valid.png     8-bit mask (only when it differs from depth validity)
  flow.png|flow.npy     forward flow [T,H,W,2]: 16-bit, 1/64 px steps (1.2) or float32
  flow_bwd.png|flow_bwd.npy   backward flow (1.1, optional; .png from 1.2)
  flow_valid.png    8-bit forward-backward consistency mask of the forward flow (1.1, optional)
Readers ignore members they do not know (forward compatible) and refuse a newer major version.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from typing import Any, Iterable

import cv2
import numpy as np

from . import codecs, stats
from .episode import CameraClip, Episode
from .errors import FormatError
from .meta_check import MetaError, check_meta
from .safe_json import load_json

FORMAT_VERSION = "1.2"  # 1.1: optional flow_bwd and flow_valid members; 1.2: 16-bit flow PNGs
FORMAT_MAJOR = 1
KEY_RE = re.compile(r"^[A-Za-z0-9_\-]+$")
MODALITIES = ("rgb", "depth", "normal", "segmentation", "valid", "flow", "flow_backward", "flow_valid")
# Decoded bytes per pixel and frame of each modality (what the readers allocate, extra masks included).
DECODED_BYTES_PER_PIXEL = {"rgb": 3, "depth": 5, "normal": 12, "segmentation": 4, "valid": 1,
                           "flow": 8, "flow_backward": 8, "flow_valid": 1}
MAX_SAMPLE_DECODED_BYTES = 4 << 30   # default per-sample budget of decoded arrays (4 GiB)
ACTION_CONVENTION = ("[x, y, z, rx, ry, rz, gripper]: target end-effector position (m, world frame) "
                     "and orientation (axis-angle, rad) for the next step; gripper 1 = closed")


@dataclass(frozen=True)
class Encoding:
    rgb: str = "png"            # "png" | "h264"
    depth: str = "png16"        # "png16" (falls back to "npy" when a clip does not fit) | "npy"
    normal: str = "png16"       # "png16" | "npy"
    flow: str = "png16"         # "png16" (falls back to "npy" beyond +-512 px) | "npy"
    png_level: int = 1          # zlib level for PNG members
    h264_crf: int = 18


def sample_key(episode_id: str, camera: str) -> str:
    key = f"{episode_id}_{camera}"
    if not KEY_RE.match(key):
        raise ValueError(f"sample key {key!r} must use only letters, digits, '_' and '-'")
    return key


def encode_clip(ep: Episode, cam: CameraClip, split: str, enc: Encoding,
                provenance: dict[str, Any], depth_stats: dict | None = None) -> dict[str, bytes]:
    """Encode one camera of an episode as WebDataset members (a dict with __key__). A dict
    passed as `depth_stats` receives the stats of the depth as stored (dataengine.stats)."""
    key = sample_key(ep.episode_id, cam.name)
    T, H, W = cam.rgb.shape[:3]
    meta: dict[str, Any] = {
        "format_version": FORMAT_VERSION, "key": key, "episode_id": ep.episode_id,
        "camera": cam.name, "source": ep.source, "split": split, "fps": ep.fps, "num_frames": T,
        "height": H, "width": W, "instruction": ep.instruction, "embodiment": ep.embodiment,
        "prompt": f"{ep.instruction} {ep.embodiment}".strip(),
        "K": cam.K.tolist(), "T_world_cam": cam.T_world_cam.tolist(),
        "keyframes": list(ep.keyframes), "members": {}, "extra": ep.extra,
    }
    members: dict[str, bytes] = {}
    _add_rgb(members, meta, cam, ep.fps, enc)
    if cam.depth is not None:
        _add_depth(members, meta, cam, enc, depth_stats)
    if cam.normal is not None:
        _add_normal(members, meta, cam, enc)
    if cam.segmentation is not None:
        members["seg.png"] = codecs.encode_png(cam.segmentation.astype(np.uint16), enc.png_level,
                                               strategy=codecs.STRATEGY_RLE)
        meta["members"]["segmentation"] = "seg.png"
        meta["segmentation"] = {"labels": {str(k): v for k, v in cam.segmentation_labels.items()}}
    if cam.valid is not None and (cam.depth is None or not np.array_equal(cam.valid, cam.depth > 0)):
        members["valid.png"] = codecs.encode_png(cam.valid.astype(np.uint8) * 255, enc.png_level)
        meta["members"]["valid"] = "valid.png"
    if cam.flow is not None:
        meta["flow"] = {"unit": "px", "direction": "forward t->t+1, last frame zero"}
        _add_flow_field(members, meta, "flow", "flow", cam.flow, enc)
    _add_flow_extras(members, meta, cam, enc)
    _add_robot(meta, ep)
    meta["provenance"] = {**provenance, "episode_seed": ep.seed,
                          "estimators": {k: v for k, v in sorted(cam.provenance.items())}}
    members["meta.json"] = json.dumps(meta, sort_keys=True, separators=(",", ":")).encode()
    return {"__key__": key, **members}


def _add_rgb(members, meta, cam, fps, enc: Encoding) -> None:
    if enc.rgb == "h264":
        members["rgb.mp4"] = codecs.encode_h264(cam.rgb, fps, enc.h264_crf)
        meta["members"]["rgb"] = "rgb.mp4"
    else:
        members["rgb.png"] = codecs.encode_png(cam.rgb, enc.png_level)
        meta["members"]["rgb"] = "rgb.png"


def _add_depth(members, meta, cam: CameraClip, enc: Encoding, stats_out: dict | None) -> None:
    valid = (cam.valid if cam.valid is not None else cam.depth > 0) & np.isfinite(cam.depth)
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


def _add_normal(members, meta, cam: CameraClip, enc: Encoding) -> None:
    if enc.normal == "npy":
        members["normal.npy"] = codecs.encode_npy(cam.normal.astype(np.float32))
        meta["members"]["normal"] = "normal.npy"
    else:
        members["normal.png"] = codecs.encode_normal_png(cam.normal)
        meta["members"]["normal"] = "normal.png"
    meta["normal"] = {"frame": "camera_opencv", "facing": "camera", "encoding": enc.normal}


def _add_flow_extras(members, meta, cam: CameraClip, enc: Encoding) -> None:
    """Backward flow and the forward-backward consistency mask (added in format 1.1; readers of
    1.0 ignore members they do not know)."""
    if cam.flow_backward is not None:
        meta.setdefault("flow", {"unit": "px"})["backward"] = "t->t-1, first frame zero"
        _add_flow_field(members, meta, "flow_backward", "flow_bwd", cam.flow_backward, enc)
    if cam.flow_valid is not None:
        members["flow_valid.png"] = codecs.encode_png(cam.flow_valid.astype(np.uint8) * 255,
                                                      enc.png_level)
        meta["members"]["flow_valid"] = "flow_valid.png"
        meta.setdefault("flow", {"unit": "px"})["valid"] = (
            "forward flow trusted: fwd-bwd check (estimated) or visible at t+1 (exact)")


def _add_flow_field(members, meta, modality: str, stem: str, flow: np.ndarray, enc: Encoding) -> None:
    """One flow member: 16-bit PNG when asked for and the values fit, float32 npy otherwise; the
    encoding per member and the step go in meta["flow"]."""
    info = meta["flow"]
    if enc.flow == "png16" and codecs.flow_fits_png16(flow):
        members[f"{stem}.png"] = codecs.encode_flow_png(flow)
        info["step_px"] = codecs.FLOW_STEP_PX
        encoding = "png16"
    else:
        members[f"{stem}.npy"] = codecs.encode_npy(flow.astype(np.float32))
        encoding = "npy"
    meta["members"][modality] = f"{stem}.{'png' if encoding == 'png16' else 'npy'}"
    info.setdefault("encoding", {})[modality] = encoding


def _add_robot(meta, ep: Episode) -> None:
    if ep.state is not None:
        meta["state"] = ep.state.tolist()
        meta["state_names"] = list(ep.state_names)
    if ep.action is not None:
        meta["action"] = ep.action.tolist()
        meta["action_convention"] = ACTION_CONVENTION
    if ep.ee_pose is not None:
        meta["ee_pose"] = ep.ee_pose.tolist()


# ----------------------------------------------------------------------------------------------
# Reading


def parse_meta(data: bytes, where: str, key: str | None = None) -> dict[str, Any]:
    """meta.json bytes -> checked dict (bounded nesting, finite numbers, field types and shapes;
    dataengine.meta_check). `key`: the tar key, which must agree with meta's own."""
    try:
        meta = load_json(data, "meta.json")
    except ValueError as exc:
        raise FormatError(f"{where}: {exc}") from None
    if not isinstance(meta, dict):
        raise FormatError(f"{where}: meta.json is a {type(meta).__name__}, expected an object")
    version = str(meta.get("format_version", ""))[:40]
    try:
        major = int(version.split(".")[0])
    except ValueError:
        raise FormatError(f"{where}: meta.json has no valid format_version (got {version!r})") from None
    if major > FORMAT_MAJOR:
        raise FormatError(f"{where}: sample format {version} is newer than this reader "
                          f"(supports {FORMAT_MAJOR}.x); upgrade tesseract-dataengine")
    for field in ("episode_id", "camera", "num_frames", "height", "width", "K", "T_world_cam", "members"):
        if field not in meta:
            raise FormatError(f"{where}: meta.json lacks required field {field!r}")
    try:
        check_meta(meta, key)
    except MetaError as exc:
        raise FormatError(f"{where}: meta.json: {exc}") from None
    return meta


def decoded_bytes(meta: dict, modalities: Iterable[str]) -> int:
    """Bytes the decoded arrays of these modalities take, from meta's (checked) sizes."""
    pixels = meta["num_frames"] * meta["height"] * meta["width"]
    return pixels * sum(DECODED_BYTES_PER_PIXEL[m] for m in modalities)


def decode_sample(members: dict[str, bytes], where: str,
                  modalities: Iterable[str] | None = None, key: str | None = None,
                  max_bytes: int = MAX_SAMPLE_DECODED_BYTES) -> dict[str, Any]:
    """Decode a sample's members into numpy arrays (channel-last) plus its metadata.

    Only the asked-for modalities are decoded (all stored ones when None). Raises FormatError naming
    `where` (shard and key) and the member on anything malformed. Every array's shape is fixed by
    the checked metadata and compared with each member's header before decoding; the sample is
    refused when its arrays would take more than `max_bytes`.
    """
    if "meta.json" not in members:
        raise FormatError(f"{where}: sample has no meta.json")
    meta = parse_meta(members["meta.json"], where, key)
    T = meta["num_frames"]
    stored = meta["members"]
    wanted = set(stored) if modalities is None else set(modalities)
    todo = [m for m in MODALITIES if m in wanted and m in stored]
    need = decoded_bytes(meta, todo)
    if need > max_bytes:
        raise FormatError(f"{where}: meta.json claims {T}x{meta['height']}x{meta['width']} frames: "
                          f"{need / 2**20:.0f} MiB decoded, more than the {max_bytes / 2**20:.0f} MiB "
                          f"per-sample budget")
    out: dict[str, Any] = {"meta": meta}
    for modality in todo:
        name = stored[modality]
        if name not in members:
            raise FormatError(f"{where}: meta.json names member {name!r} but the sample lacks it")
        try:
            _decode_member(out, modality, members[name], name, meta, T)
        except (ValueError, KeyError, TypeError, IndexError, OverflowError, cv2.error) as exc:
            raise FormatError(f"{where}: member {name!r}: {exc}") from exc
    return out


def _decode_member(out, modality, data, name, meta, T) -> None:
    hw = (meta["height"], meta["width"])
    if modality == "rgb":
        out["rgb"] = codecs.decode_h264(data, T, hw) if name.endswith(".mp4") else \
            codecs.decode_png(data, T, 3, np.uint8, hw)
    elif modality == "depth":
        info = meta["depth"]
        if name.endswith(".npy"):
            out["depth"] = codecs.decode_npy(data, (T, *hw), np.float32)
        else:
            out["depth"], out["depth_valid"] = codecs.decode_depth_png(
                data, T, float(info["offset"]), float(info["step"]), hw)
    elif modality == "normal":
        out["normal"] = codecs.decode_npy(data, (T, *hw, 3), np.float32) if name.endswith(".npy") \
            else codecs.decode_normal_png(data, T, hw)
    elif modality == "segmentation":
        out["segmentation"] = codecs.decode_png(data, T, 1, np.uint16, hw).astype(np.int32)
    elif modality == "valid":
        out["valid"] = codecs.decode_png(data, T, 1, np.uint8, hw) > 0
    elif modality in ("flow", "flow_backward"):
        out[modality] = codecs.decode_npy(data, (T, *hw, 2), np.float32) if name.endswith(".npy") \
            else codecs.decode_flow_png(data, T, float(meta["flow"]["step_px"]), hw)
    elif modality == "flow_valid":
        out["flow_valid"] = codecs.decode_png(data, T, 1, np.uint8, hw) > 0
