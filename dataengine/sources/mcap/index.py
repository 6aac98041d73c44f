"""Splitting MCAP logs into episodes: one per file, at gaps in the colour stream, or at the
messages of a marker topic (each marker starts an episode that runs to the next one).

The index is plain data (picklable with the source). A file that cannot be indexed becomes one
episode that raises its error when read, so the recipe's error policy decides about it.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import InputError
from ..inputs import InputItem


@dataclass(frozen=True)
class EpisodeRef:
    item: int                       # index into the source's files
    episode_in_file: int | None     # None: the whole file
    start_ns: int | None = None     # first and last colour message of the episode (inclusive)
    end_ns: int | None = None
    error: str | None = None        # why the file could not be indexed


def open_reader(path: Path, label: str, f):
    """An MCAP reader with the ROS 2 decoder; InputError for empty, foreign or corrupt files."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    if path.stat().st_size == 0:
        raise InputError(f"{label}: empty file (0 bytes)")
    try:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        reader.get_header()
    except Exception as exc:  # noqa: BLE001 - the mcap library raises many types for bad bytes
        raise InputError(f"{label}: not a readable MCAP log ({type(exc).__name__}: {exc})") from exc
    return reader


@contextmanager
def log_errors(label: str):
    """Whatever the mcap library raises on bad bytes (it has many types) becomes an InputError
    naming the file; the original stays chained for debugging."""
    try:
        yield
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise InputError(f"{label}: the log is truncated or corrupt ({type(exc).__name__}: "
                         f"{exc})") from exc


def message_times(reader, topic: str, label: str) -> np.ndarray:
    try:
        return np.array([m.log_time for _, _, m in reader.iter_messages(topics=[topic])], np.int64)
    except Exception as exc:  # noqa: BLE001
        raise InputError(f"{label}: reading topic {topic!r} failed, the log is truncated or "
                         f"corrupt ({type(exc).__name__}: {exc})") from exc


def split_times(colour_ns: np.ndarray, split: str, gap_s: float, marker_ns: np.ndarray | None,
                min_frames: int) -> list[tuple[int, int]]:
    """(start_ns, end_ns) of every episode, each with at least min_frames colour frames."""
    if colour_ns.size == 0:
        return []
    if split == "gap":
        cuts = np.flatnonzero(np.diff(colour_ns) > gap_s * 1e9) + 1
        groups = np.split(colour_ns, cuts)
    else:
        edges = np.append(np.sort(marker_ns), np.iinfo(np.int64).max)
        groups = [colour_ns[(colour_ns >= a) & (colour_ns < b)] for a, b in zip(edges[:-1], edges[1:])]
    return [(int(g[0]), int(g[-1])) for g in groups if len(g) >= min_frames]


def index_file(i: int, item: InputItem, params, detect) -> list[EpisodeRef]:
    """Episodes of one file (for split 'gap' or 'marker'); errors become one failing episode."""
    try:
        with open(item.path, "rb") as f, log_errors(item.name):
            reader = open_reader(item.path, item.name, f)
            topics = detect(reader, item.name)
            colour = message_times(reader, topics.color, item.name)
            markers = None
            if params.split == "marker":
                markers = message_times(reader, params.marker_topic, item.name)
                if markers.size == 0:
                    raise InputError(f"{item.name}: marker topic {params.marker_topic!r} has no "
                                     f"messages (is it in the log?)")
        spans = split_times(colour, params.split, params.gap_s, markers, params.min_frames)
        if not spans:
            raise InputError(f"{item.name}: no episode with at least {params.min_frames} frames on "
                             f"{topics.color!r}")
        return [EpisodeRef(i, k, a, b) for k, (a, b) in enumerate(spans)]
    except InputError as exc:
        return [EpisodeRef(i, None, error=str(exc))]
