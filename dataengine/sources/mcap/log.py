"""MCAP robot logs (ROS 2 messages, read with the mcap libraries: no ROS install) as episodes.

Per episode: colour frames (sensor_msgs/Image or CompressedImage), optional depth aligned to the
colour camera (16UC1 mm or 32FC1 m, Image or compressedDepth) used as metric sensor depth,
intrinsics from sensor_msgs/CameraInfo, robot state from sensor_msgs/JointState, instruction text
from a std_msgs/String topic. Topics are found by type and encoding unless named
(sources/mcap_topics.py); episodes are split by file, time gaps or a marker topic
(sources/mcap_index.py). Depth and joint states are matched to each kept colour frame by nearest
log time within `sync_tolerance_s`.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from ...errors import InputError
from ..inputs import MCAP_EXTENSIONS, InputItem, expand_files
from ..instructions import InstructionOptions, lookup_instruction
from ..real_clip import make_camera_clip, make_episode
from ..resample import FrameOptions, select_indices
from .index import EpisodeRef, index_file, log_errors, open_reader
from .read import read_episode
from .topics import detect_topics


class McapSource:
    class Params(FrameOptions, InstructionOptions):
        paths: list[str] = Field(min_length=1, description="MCAP files, folders or glob patterns")
        color_topic: str | None = None
        depth_topic: str | None = None
        camera_info_topic: str | None = None
        joint_states_topic: str | None = None
        instruction_topic: str | None = Field(None, description="std_msgs/String with the task")
        use_depth: bool = Field(True, description="read the depth topic when there is one")
        split: Literal["file", "gap", "marker"] = "file"
        gap_s: float = Field(1.0, gt=0, description="split: gap: a pause this long starts an episode")
        marker_topic: str | None = Field(None, description="split: marker: each message starts one")
        min_frames: int = Field(2, ge=1, description="shorter episodes (gap/marker) are dropped")
        depth_scale_16u: float = Field(0.001, gt=0, description="metres per unit of 16UC1 depth")
        sync_tolerance_s: float = Field(0.05, ge=0)
        camera: str = Field("main", pattern=r"^[A-Za-z0-9_\-]+$")

        @model_validator(mode="after")
        def _marker_needs_topic(self):
            if self.split == "marker" and not self.marker_topic:
                raise ValueError("split: marker needs marker_topic")
            return self

    def __init__(self, params: "McapSource.Params", name: str):
        self.params, self.name = params, name
        self._items: list[InputItem] | None = None
        self._index: list[EpisodeRef] | None = None

    def items(self) -> list[InputItem]:
        if self._items is None:
            self._items = expand_files(self.params.paths, MCAP_EXTENSIONS, "MCAP logs")
        return self._items

    def index(self) -> list[EpisodeRef]:
        if self._index is None:
            if self.params.split == "file":
                self._index = [EpisodeRef(i, None) for i in range(len(self.items()))]
            else:
                self._index = [ref for i, item in enumerate(self.items())
                               for ref in index_file(i, item, self.params, self.detect)]
        return self._index

    def num_episodes(self) -> int:
        return len(self.index())

    def detect(self, reader, label: str):
        p = self.params
        return detect_topics(reader, label, p.color_topic, p.depth_topic if p.use_depth else None,
                             p.camera_info_topic, p.joint_states_topic)

    def episode(self, index: int, seed: int):
        ref = self.index()[index]
        if ref.error:
            raise InputError(ref.error)
        item = self.items()[ref.item]
        label = item.name if ref.episode_in_file is None else f"{item.name} episode {ref.episode_in_file}"
        with open(item.path, "rb") as f, log_errors(item.name):
            reader = open_reader(item.path, item.name, f)
            topics = self.detect(reader, item.name)
            if not self.params.use_depth:
                topics = type(topics)(topics.color, topics.color_type, None, None,
                                      topics.camera_info, topics.joint_states)
            log = read_episode(reader, topics, self.params, ref, label,
                               lambda times, fps: select_indices(times, fps, self.params, label))
        return self._to_episode(index, seed, item, ref, label, topics, log)

    def _to_episode(self, index, seed, item, ref, label, topics, log):
        p = self.params
        prov = {"name": "sensor", "version": "1", "weights": None,
                "params": {"topic": topics.depth, "encoding": log.depth_encoding,
                           "scale_16u_m": p.depth_scale_16u}}
        clip, k_note = make_camera_clip(p.camera, log.rgb, p, label, depth=log.depth, K=log.K,
                                        depth_provenance=prov)
        if log.K is not None:
            k_note = f"camera info {topics.camera_info}"
        instruction, embodiment = lookup_instruction(p, item, ref.episode_in_file)
        extra = {"file": item.name, "episode_in_file": ref.episode_in_file, "intrinsics": k_note,
                 "topics": {k: v for k, v in vars(topics).items() if v is not None},
                 "source_fps": log.source_fps, "source_frames": log.source_frames,
                 "frame_indices": log.indices.tolist(), "poses": "unknown: identity"}
        return make_episode(self.name, index, seed, log.fps, log.instruction or instruction,
                            embodiment, clip, extra, log.state, log.state_names)
