"""Stored samples regrouped into episodes (all cameras of one episode), for exporters."""

from __future__ import annotations

from dataclasses import dataclass
from itertools import groupby
from typing import Any, Iterator

import numpy as np

from ..errors import FormatError, InputError
from ..safe_paths import check_name
from ..stored import iter_samples

PER_FRAME_META = ("T_world_cam", "action", "state", "ee_pose")


@dataclass
class StoredEpisode:
    episode_id: str
    samples: list[dict[str, Any]]   # decode_sample outputs, one per camera, stored order

    @property
    def meta(self) -> dict[str, Any]:
        return self.samples[0]["meta"]

    @property
    def cameras(self) -> list[str]:
        return [s["meta"]["camera"] for s in self.samples]

    @property
    def num_frames(self) -> int:
        return int(self.meta["num_frames"])

    @property
    def fps(self) -> float:
        return float(self.meta.get("fps", 0)) or 10.0

    def resampled(self, fps: float) -> "StoredEpisode":
        """The episode at another frame rate, by nearest frame in time (all cameras, per-frame
        metadata and keyframes follow). Used where a format needs one fixed rate (LeRobot)."""
        duration = self.num_frames / self.fps
        count = max(1, int(round(duration * fps)))
        idx = np.minimum(np.rint(np.arange(count) * self.fps / fps).astype(int), self.num_frames - 1)
        samples = []
        for s in self.samples:
            meta = dict(s["meta"])
            for key in PER_FRAME_META:
                if key in meta:
                    meta[key] = [meta[key][i] for i in idx]
            meta["keyframes"] = sorted({int(np.abs(idx - k).argmin()) for k in meta.get("keyframes", [])})
            meta.update(num_frames=count, fps=float(fps), resampled_from_fps=self.fps)
            arrays = {k: v[idx] for k, v in s.items() if isinstance(v, np.ndarray) and v.ndim >= 1
                      and v.shape[0] == self.num_frames}
            samples.append({**s, **arrays, "meta": meta})
        return StoredEpisode(self.episode_id, samples)

    def series(self, name: str) -> np.ndarray | None:
        """Episode-level per-frame array from the metadata (action, state, ee_pose), or None."""
        return None if name not in self.meta else np.asarray(self.meta[name], np.float64)


def iter_episodes(source, episodes: int | None = None) -> Iterator[StoredEpisode]:
    """Episodes in stored order. The build writes an episode's cameras next to each other, so
    consecutive samples are grouped; an episode that reappears later is a format error."""
    seen: set[str] = set()
    stream = (_checked(source, s) for s in iter_samples(source, samples=None))
    for ep_id, group in groupby(stream, key=lambda s: s["meta"]["episode_id"]):
        if ep_id in seen:
            raise FormatError(f"{source}: episode {ep_id!r} is split across non-adjacent samples")
        seen.add(ep_id)
        ep = StoredEpisode(ep_id, list(group))
        if len({s["meta"]["num_frames"] for s in ep.samples}) != 1:
            raise FormatError(f"{source}: episode {ep_id!r} cameras differ in frame count")
        if len(set(ep.cameras)) != len(ep.cameras):
            # Two samples of one camera would write the same video file and feature keys.
            raise InputError(f"{source}: episode {ep_id!r} has a camera twice: {ep.cameras}")
        yield ep
        if episodes is not None and len(seen) >= episodes:
            return


def _checked(source, sample: dict) -> dict:
    """The sample, if the metadata exporters use as names is usable. Camera names become file
    names (LeRobot videos) and topics (MCAP), so they must be plain path components; episode ids
    and instructions are only ever data (table cells, JSON), so they must just be strings."""
    meta = sample["meta"]
    key = repr(meta.get("key", "?"))[:80]
    check_name(meta["camera"], f"{source}: sample {key}: field 'camera'")
    for field in ("episode_id", "instruction"):
        if field in meta and not isinstance(meta[field], str):
            raise InputError(f"{source}: sample {key}: field {field!r}: expected a string, "
                             f"got {type(meta[field]).__name__}")
    return sample
