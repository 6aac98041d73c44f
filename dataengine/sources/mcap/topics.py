"""Finding the colour, depth, camera-info and joint-state topics of an MCAP log by message type
and encoding, when that is unambiguous. Otherwise the InputError lists the candidates and the
option that names one (recipe `color_topic`, ...; `dataengine annotate --color-topic`, ...)."""

from __future__ import annotations

from dataclasses import dataclass

from ...errors import InputError
from .ros_images import is_compressed_depth, is_depth_encoding

TYPES = ("Image", "CompressedImage", "CameraInfo", "JointState", "String", "Bool", "Empty")


def short_type(schema_name: str) -> str:
    """'sensor_msgs/msg/Image' and 'sensor_msgs/Image' -> 'Image'."""
    return schema_name.rsplit("/", 1)[-1]


@dataclass(frozen=True)
class Topics:
    color: str
    color_type: str                # Image | CompressedImage
    depth: str | None = None
    depth_type: str | None = None
    camera_info: str | None = None
    joint_states: str | None = None


def channel_types(reader) -> dict[str, str]:
    """topic -> full schema name, from the log's summary (or a scan when it has none)."""
    summary = reader.get_summary()
    if summary is not None and summary.channels:
        return {ch.topic: summary.schemas[ch.schema_id].name if ch.schema_id in summary.schemas else ""
                for ch in summary.channels.values()}
    found = {}
    for schema, channel, _ in reader.iter_messages():
        found.setdefault(channel.topic, schema.name if schema else "")
    return found


def peek(reader, topic: str):
    for _, _, _, msg in reader.iter_decoded_messages(topics=[topic]):
        return msg
    return None


def detect_topics(reader, label: str, color=None, depth=None, camera_info=None, joint_states=None
                  ) -> Topics:
    types = channel_types(reader)
    short = {t: short_type(n) for t, n in types.items()}
    for option, topic in (("color_topic", color), ("depth_topic", depth),
                          ("camera_info_topic", camera_info), ("joint_states_topic", joint_states)):
        if topic is not None and topic not in types:
            raise InputError(f"{label}: {option} {topic!r} is not in the log; topics: "
                             f"{_listing(types)}")
    colours, depths = _classify_images(reader, short)
    color = color or _one(colours, label, "colour image", "color_topic", required=True)
    depth = depth or _one([t for t in depths if t != color], label, "depth image", "depth_topic")
    infos = [t for t, s in short.items() if s == "CameraInfo"]
    if camera_info is None and len(infos) > 1:
        near = [t for t in infos if t.rsplit("/", 1)[0] == color.rsplit("/", 1)[0] or
                t.rsplit("/", 1)[0] == color.rsplit("/", 2)[0]]
        infos = near if len(near) == 1 else infos
    camera_info = camera_info or _one(infos, label, "camera info", "camera_info_topic")
    joints = joint_states or _one([t for t, s in short.items() if s == "JointState"], label,
                                  "joint state", "joint_states_topic")
    return Topics(color, short[color], depth, short.get(depth) if depth else None, camera_info, joints)


def _classify_images(reader, short: dict[str, str]) -> tuple[list[str], list[str]]:
    colours, depths = [], []
    for topic, kind in sorted(short.items()):
        if kind not in ("Image", "CompressedImage"):
            continue
        msg = peek(reader, topic)
        if msg is None:
            continue
        is_depth = is_compressed_depth(str(msg.format)) if kind == "CompressedImage" else \
            is_depth_encoding(str(msg.encoding))
        (depths if is_depth else colours).append(topic)
    return colours, depths


def _one(candidates: list[str], label: str, what: str, option: str, required: bool = False):
    if len(candidates) == 1:
        return candidates[0]
    if not candidates:
        if required:
            raise InputError(f"{label}: no {what} topic found (sensor_msgs Image or CompressedImage "
                             f"with a colour encoding); name one with {option}")
        return None
    raise InputError(f"{label}: several {what} topics: {', '.join(candidates)}; name one with "
                     f"{option} (recipe) or --{option.replace('_', '-')} "
                     f"(dataengine annotate)")


def _listing(types: dict[str, str]) -> str:
    return ", ".join(f"{t} ({n})" for t, n in sorted(types.items())) or "none"
