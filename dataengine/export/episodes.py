"""Stored samples regrouped into episodes (all cameras of one episode), for exporters."""

from __future__ import annotations

from dataclasses import dataclass
from itertools import groupby
from typing import Any, Iterator

import numpy as np

from ..errors import FormatError
from ..inspect.run import iter_samples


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

    def series(self, name: str) -> np.ndarray | None:
        """Episode-level per-frame array from the metadata (action, state, ee_pose), or None."""
        return None if name not in self.meta else np.asarray(self.meta[name], np.float64)


def iter_episodes(source, episodes: int | None = None) -> Iterator[StoredEpisode]:
    """Episodes in stored order. The build writes an episode's cameras next to each other, so
    consecutive samples are grouped; an episode that reappears later is a format error."""
    seen: set[str] = set()
    stream = iter_samples(source, samples=None)
    for ep_id, group in groupby(stream, key=lambda s: s["meta"]["episode_id"]):
        if ep_id in seen:
            raise FormatError(f"{source}: episode {ep_id!r} is split across non-adjacent samples")
        seen.add(ep_id)
        ep = StoredEpisode(ep_id, list(group))
        if len({s["meta"]["num_frames"] for s in ep.samples}) != 1:
            raise FormatError(f"{source}: episode {ep_id!r} cameras differ in frame count")
        yield ep
        if episodes is not None and len(seen) >= episodes:
            return
