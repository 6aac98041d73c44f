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
from typing import Any, Iterable

import cv2

from .encoding import Encoding
from .episode import CameraClip, Episode
from .errors import FormatError
from .meta_check import MetaError, check_meta
from .modalities import BY_NAME, NAMES, TABLE
from .safe_json import load_json

FORMAT_VERSION = "1.2"  # 1.1: optional flow_bwd and flow_valid members; 1.2: 16-bit flow PNGs
FORMAT_MAJOR = 1
KEY_RE = re.compile(r"^[A-Za-z0-9_\-]+$")
MODALITIES = NAMES                    # every modality, in table order (dataengine/modalities.py)
MAX_SAMPLE_DECODED_BYTES = 4 << 30   # default per-sample budget of decoded arrays (4 GiB)
ACTION_CONVENTION = ("[x, y, z, rx, ry, rz, gripper]: target end-effector position (m, world frame) "
                     "and orientation (axis-angle, rad) for the next step; gripper 1 = closed")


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
    for modality in TABLE:
        if getattr(cam, modality.name) is not None:
            modality.encode(members, meta, cam, enc, depth_stats)
    _add_robot(meta, ep)
    meta["provenance"] = {**provenance, "episode_seed": ep.seed,
                          "estimators": {k: v for k, v in sorted(cam.provenance.items())}}
    members["meta.json"] = json.dumps(meta, sort_keys=True, separators=(",", ":")).encode()
    return {"__key__": key, **members}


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
    return pixels * sum(BY_NAME[m].decoded_bytes for m in modalities)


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
    hw = (meta["height"], meta["width"])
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
            out.update(BY_NAME[modality].decode(members[name], name, meta, T, hw))
        except (ValueError, KeyError, TypeError, IndexError, OverflowError, cv2.error) as exc:
            raise FormatError(f"{where}: member {name!r}: {exc}") from exc
    return out
