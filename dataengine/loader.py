"""Streaming loader: `open_dataset(source, ...)` -> a torch IterableDataset of clip dicts.

Stages, in this fixed order, per worker:
  1. shard list   (folder / manifest / URLs / brace pattern; split filter; per-epoch shard shuffle)
  2. partition    (this rank's and worker's share: exact-once, balanced within one sample)
  3. read         (stream tar members; bounded sizes; no unpickling; a sample key stored twice refused)
  4. decode       (only the asked-for modalities; the value checks `verify` makes: verify_values.py)
  5. frames       (whole clip, N evenly spaced, keyframes, or a strided window)
  6. resize/crop  (intrinsics adjusted)
  7. shuffle      (buffer, deterministic per (seed, epoch, rank, worker))
  8. to tensors   (channel-first)
Every stage reports errors through one policy: on_error="raise" (default) raises naming the shard
and sample; on_error="skip" skips the sample or the rest of the shard, warns, and records one entry
per lost sample in `ClipDataset.errors` (shared by DataLoader workers: dataengine/skip_log.py).
A shard that holds fewer samples than its manifest entry says is an error, not a short epoch.
"""

from __future__ import annotations

import json
import logging
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np
import torch
from torch.utils.data import IterableDataset, get_worker_info

import cv2

from .errors import FormatError, InputError, ShardError
from .format import MAX_SAMPLE_DECODED_BYTES, MODALITIES, decode_sample
from .frames import apply_resize_crop, select_frames
from .manifest import MANIFEST, read_manifest
from .modalities import ARRAYS
from .meta_check import MAX_FRAMES, MAX_SIDE
from .seeds import derive_seed
from .shards import iter_tar_samples
from .skip_log import SkipLog
from .verify_values import value_problems

log = logging.getLogger(__name__)
DEFAULT_MODALITIES = ("rgb", "depth", "normal")


@dataclass(frozen=True)
class ShardRef:
    url: str
    samples: int | None = None   # known from a manifest; None for bare URLs
    split: str | None = None
    # the manifest's key list, read once when the dataset is opened (duplicate_owners), then dropped
    keys: tuple[str, ...] | None = field(default=None, compare=False, repr=False)


def resolve_shards(source, split: str | Sequence[str] | None = None) -> list[ShardRef]:
    """Shard list from a dataset folder, a manifest.json, a .tar path/URL, a brace pattern or a list."""
    if isinstance(source, (list, tuple)):
        refs = [r for s in source for r in resolve_shards(s)]
    else:
        text = str(source)
        is_url = "://" in text or text.startswith("pipe:")
        if text.endswith(".json") or (not is_url and Path(text).is_dir()) or _is_remote_dataset(text):
            store, manifest = read_manifest(text)
            refs = [ShardRef(store.join(s["path"]), s["samples"], s.get("split"), _listed_keys(s))
                    for s in manifest["shards"]]
        elif "{" in text:
            import braceexpand

            refs = [ShardRef(u) for u in braceexpand.braceexpand(text)]
        elif is_url or text.endswith(".tar"):
            if not is_url and not Path(text).is_file():
                raise InputError(f"{text}: no such shard file")
            refs = [ShardRef(text)]
        else:
            raise InputError(f"{text}: not a dataset folder (no {MANIFEST}), manifest, .tar or URL")
    if split is not None:
        wanted = {split} if isinstance(split, str) else set(split)
        if any(r.split is None for r in refs):
            raise InputError("split= needs a dataset folder or manifest (bare shard URLs carry no split)")
        refs = [r for r in refs if r.split in wanted]
    return refs


def _listed_keys(entry: dict) -> tuple[str, ...] | None:
    keys = entry.get("keys")
    if isinstance(keys, list) and all(isinstance(k, str) for k in keys):
        return tuple(keys)
    return None   # an older or malformed list: duplicates are then found while reading


def duplicate_owners(refs: list[ShardRef]) -> dict[str, tuple[str, int]]:
    """key -> (shard, index) of its first stored occurrence, for the keys the manifests list more
    than once (only those are kept: a dataset of unique keys costs nothing while reading)."""
    counts: dict[str, int] = {}
    for r in refs:
        for k in r.keys or ():
            counts[k] = counts.get(k, 0) + 1
    owners: dict[str, tuple[str, int]] = {}
    for r in refs:
        for i, k in enumerate(r.keys or ()):
            if counts[k] > 1 and k not in owners:
                owners[k] = (r.url, i)
    return owners


def _is_remote_dataset(text: str) -> bool:
    """An fsspec URL (s3://, gs://, ...) that is not a shard or pattern: a dataset root."""
    scheme = text.split("://", 1)[0] if "://" in text else ""
    return bool(scheme) and scheme not in ("http", "https", "pipe") and not text.endswith(".tar") \
        and "{" not in text


def partition(refs: list[ShardRef], part: int, parts: int) -> list[tuple[ShardRef, int, int | None]]:
    """This part's (shard, first sample, stop sample) slices; exact-once over all parts.

    With known counts: the epoch's samples, in shard order, are cut into `parts` contiguous ranges
    of equal size (+-1), so no worker starves even when shards are fewer than workers. Without
    counts: whole shards round-robin if there are enough, else every part reads every shard and keeps
    every parts-th sample (stop=None and first=-1 marks that mode).
    """
    if refs and all(r.samples is not None for r in refs):
        total = sum(r.samples for r in refs)
        lo, hi = total * part // parts, total * (part + 1) // parts
        out, start = [], 0
        for r in refs:
            a, b = max(lo, start), min(hi, start + r.samples)
            if a < b:
                out.append((r, a - start, b - start))
            start += r.samples
        return out
    if len(refs) >= parts:
        return [(r, 0, None) for i, r in enumerate(refs) if i % parts == part]
    return [(r, -1, None) for r in refs]


@dataclass
class ClipDataset(IterableDataset):
    """Iterable of clip dicts. Use `set_epoch(e)` between epochs for a new deterministic shuffle."""

    shards: list[ShardRef]
    modalities: tuple[str, ...] | None = DEFAULT_MODALITIES
    num_frames: int | None = None
    clip_len: int | None = None
    frame_stride: int = 1
    clip_start: str = "first"
    keyframes_only: bool = False
    resize: tuple[int, int] | None = None
    crop: tuple[int, int] | None = None
    shuffle: bool = False
    shuffle_buffer: int = 32
    seed: int = 0
    rank: int | None = None
    world_size: int | None = None
    on_error: str = "raise"
    with_meta: bool = False
    epoch: int = 0
    max_sample_bytes: int = MAX_SAMPLE_DECODED_BYTES
    error_log: str | None = None     # where skipped samples are recorded (None: a temporary file)
    _skips: SkipLog | None = field(default=None, init=False, repr=False)
    _first_of: dict = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self):
        super().__init__()
        if self.on_error not in ("raise", "skip"):
            raise ValueError(f"on_error must be 'raise' or 'skip', got {self.on_error!r}")
        if self.modalities is not None:
            unknown = set(self.modalities) - set(MODALITIES)
            if unknown:
                raise ValueError(f"unknown modalities {sorted(unknown)}; known: {MODALITIES}")
        check_options(self)
        self._first_of = duplicate_owners(self.shards)
        self.shards = [replace(r, keys=None) for r in self.shards]
        if self.on_error == "skip":
            self._skips = SkipLog(self.error_log)

    @property
    def errors(self) -> list[str]:
        """One message per sample lost under on_error="skip", from this process and every
        DataLoader worker, all epochs so far (`clear_errors()` starts over)."""
        return [e["error"] for e in self._skips.entries()] if self._skips else []

    def clear_errors(self) -> None:
        if self._skips:
            self._skips.clear()

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def _rank_world(self) -> tuple[int, int]:
        if self.rank is not None:
            return self.rank, self.world_size or 1
        if torch.distributed.is_available() and torch.distributed.is_initialized():
            return torch.distributed.get_rank(), torch.distributed.get_world_size()
        return 0, 1

    def _part(self) -> tuple[int, int]:
        rank, world = self._rank_world()
        info = get_worker_info()
        workers, wid = (info.num_workers, info.id) if info else (1, 0)
        return rank * workers + wid, world * workers

    def __len__(self) -> int:
        """Samples this rank yields per epoch (needs counts from a manifest)."""
        if any(r.samples is None for r in self.shards):
            raise TypeError("length unknown: shard URLs without a manifest")
        total = sum(r.samples for r in self.shards)
        rank, world = self._rank_world()
        return total * (rank + 1) // world - total * rank // world

    def epoch_shards(self) -> list[ShardRef]:
        refs = list(self.shards)
        if self.shuffle:
            rng = np.random.default_rng(derive_seed(self.seed, "shards", self.epoch))
            refs = [refs[i] for i in rng.permutation(len(refs))]
        return refs

    def __iter__(self) -> Iterator[dict[str, Any]]:
        part, parts = self._part()
        items = self._read(partition(self.epoch_shards(), part, parts), part, parts)
        items = (x for x in (self._decode(url, key, m) for url, key, m in items) if x is not None)
        if self.shuffle:
            items = self._shuffle(items, part)
        return items

    def _read(self, slices, part, parts) -> Iterator[tuple[str, str, dict]]:
        delivered: dict[str, str] = {}   # key -> shard, this worker's pass (duplicate keys)
        for ref, first, stop in slices:
            seen = 0   # samples of this shard read so far
            try:
                for i, (key, members) in enumerate(iter_tar_samples(ref.url)):
                    seen = i + 1
                    if stop is not None and i >= stop:
                        break
                    if ((first >= 0 and i >= first) or (first < 0 and i % parts == part)) \
                            and self._unique(ref.url, i, key, delivered):
                        yield ref.url, key, members
                if stop is not None and seen < stop:
                    raise ShardError(f"{ref.url}: shard ends after {seen} samples, the manifest "
                                     f"lists {ref.samples} (truncated or replaced?)")
            except ShardError as exc:
                lost = None if stop is None else max(0, stop - max(first, seen))
                self._error(exc, lost)

    def _unique(self, url: str, index: int, key: str, delivered: dict[str, str]) -> bool:
        """False (after the error policy) for a key stored twice: the first stored occurrence
        wins, from the manifests' key lists; without them, the first this worker reads."""
        owner = self._first_of.get(key)
        if owner is not None and owner != (url, index):
            first = f"{owner[0]} sample {owner[1]}"
        elif key in delivered:
            first = delivered[key]
        else:
            delivered[key] = url
            return True
        self._error(FormatError(f"{url}: sample {key!r}: duplicate sample key (first stored in "
                                f"{first}); keys must be unique within a dataset"))
        return False

    def _decode(self, url: str, key: str, members: dict) -> dict | None:
        where = f"{url}: sample {key!r}"
        try:
            try:
                out = decode_sample(members, where, self.modalities, key, self.max_sample_bytes)
                problems = value_problems(out, where)   # the samples `verify` calls bad
                if problems:
                    raise FormatError(problems[0])
                meta = out["meta"]
                idx = select_frames(meta, self.num_frames, self.clip_len, self.frame_stride,
                                    self.clip_start, self.keyframes_only,
                                    derive_seed(self.seed, "clip", self.epoch, key), where)
                out = apply_resize_crop(out, idx, self.resize, self.crop)
                return to_tensors(out, idx, key, self.with_meta)
            except (ValueError, TypeError, KeyError, IndexError, OverflowError, cv2.error) as exc:
                # Anything past decoding that the checks did not foresee: still named, still skippable.
                raise FormatError(f"{where}: {type(exc).__name__}: {exc}") from exc
        except FormatError as exc:
            self._error(exc)
            return None

    def _error(self, exc: FormatError, lost: int | None = 1) -> None:
        """The one error policy of every stage: raise, or skip + warn + record one entry per lost
        sample (never silently). `lost`: samples lost with this error (None: unknown, the rest of
        a shard without a manifest count)."""
        if self.on_error == "raise":
            raise exc
        if lost is None:
            self._skips.add(f"{exc} (the rest of the shard: count unknown)", self.epoch)
        for j in range(lost or 0):
            self._skips.add(str(exc) if lost == 1 else f"{exc} (lost sample {j + 1} of {lost})", self.epoch)
        log.warning("skipped: %s", exc)
        warnings.warn(f"skipped: {exc}", RuntimeWarning, stacklevel=2)

    def _shuffle(self, items, part) -> Iterator:
        rng = np.random.default_rng(derive_seed(self.seed, "buffer", self.epoch, part))
        buf = []
        for item in items:
            buf.append(item)
            if len(buf) >= self.shuffle_buffer:
                j = int(rng.integers(len(buf)))
                buf[j], buf[-1] = buf[-1], buf[j]
                yield buf.pop()
        rng.shuffle(buf)
        yield from buf


def check_options(ds: ClipDataset) -> None:
    """Options checked when the dataset is opened, not at the first sample (ValueError naming it)."""
    def positive(name, value, hi):
        if value is not None and (not isinstance(value, (int, np.integer)) or isinstance(value, bool)
                                  or not 1 <= value <= hi):
            raise ValueError(f"{name} must be an integer in [1, {hi}], got {value!r}")

    positive("num_frames", ds.num_frames, MAX_FRAMES)
    positive("clip_len", ds.clip_len, MAX_FRAMES)
    positive("frame_stride", ds.frame_stride, MAX_FRAMES)
    positive("shuffle_buffer", ds.shuffle_buffer, 1 << 20)
    positive("max_sample_bytes", ds.max_sample_bytes, 1 << 50)
    for name in ("resize", "crop"):
        size = getattr(ds, name)
        if size is not None:
            if not isinstance(size, (tuple, list)) or len(size) != 2:
                raise ValueError(f"{name} must be (height, width), got {size!r}")
            for v in size:
                positive(f"{name} side", v, MAX_SIDE)
    if ds.clip_start not in ("first", "random"):
        raise ValueError(f"clip_start must be 'first' or 'random', got {ds.clip_start!r}")
    if ds.num_frames is not None and ds.clip_len is not None:
        raise ValueError("num_frames and clip_len are exclusive: pick one frame selection")


def to_tensors(out: dict, idx: np.ndarray, key: str, with_meta: bool) -> dict[str, Any]:
    meta = out["meta"]
    item: dict[str, Any] = {
        "key": key, "episode_id": meta["episode_id"], "camera": meta["camera"],
        "instruction": meta.get("instruction", ""), "embodiment": meta.get("embodiment", ""),
        "split": meta.get("split", ""), "depth_kind": meta.get("depth", {}).get("kind", ""),
        "fps": float(meta.get("fps", 0.0)), "frame_index": torch.from_numpy(idx.astype(np.int64)),
        "K": torch.tensor(out["K"], dtype=torch.float32),
        "T_world_cam": torch.tensor(np.asarray(meta["T_world_cam"])[idx], dtype=torch.float32),
    }
    if item["depth_kind"] == "metric":
        out.pop("depth_valid", None)  # metric depth marks invalid pixels with 0: derivable, not shipped
    for name in ARRAYS:           # channel-last arrays -> channel-first tensors
        if name in out:
            arr = torch.from_numpy(np.ascontiguousarray(out[name]))
            item[name] = arr.permute(0, 3, 1, 2) if arr.ndim == 4 else arr[:, None]
    for name in ("action", "state", "ee_pose"):
        if name in meta:
            item[name] = torch.tensor(np.asarray(meta[name], dtype=np.float32)[idx])
    if with_meta:
        item["meta"] = json.dumps(meta)
    return item


def open_dataset(
    source,
    *,
    split: str | Sequence[str] | None = None,
    modalities: Sequence[str] | None | str = "stored",
    num_frames: int | None = None,
    clip_len: int | None = None,
    frame_stride: int = 1,
    clip_start: str = "first",
    keyframes_only: bool = False,
    resize: tuple[int, int] | None = None,
    crop: tuple[int, int] | None = None,
    shuffle: bool = False,
    shuffle_buffer: int = 32,
    seed: int = 0,
    rank: int | None = None,
    world_size: int | None = None,
    on_error: str = "raise",
    max_sample_bytes: int = MAX_SAMPLE_DECODED_BYTES,
    error_log: str | None = None,
    with_meta: bool = False,
) -> ClipDataset:
    """Open a dataset folder, manifest, shard path/URL, brace pattern or list of those.

    Defaults follow docs/loader.md: every stored sample exactly once, whole clips, stored
    resolution, all splits, all stored modalities. `modalities`: a list of names, or None /
    "stored" for all. Frame selection: `num_frames` (N evenly spaced) or `clip_len` +
    `frame_stride` + `clip_start` ("first" | "random"), or `keyframes_only`. `resize`/`crop`:
    (H, W). `on_error`: "raise" | "skip" (lost samples in `.errors`). Every option is checked
    when the dataset is opened (ClipDataset.__post_init__): a bad value is a ValueError naming it,
    a misspelt one a TypeError.
    """
    if isinstance(modalities, str):
        if modalities != "stored":
            raise ValueError("modalities must be a list of names, None or 'stored'")
        modalities = None
    elif modalities is not None and (not isinstance(modalities, (list, tuple))
                                     or not all(isinstance(m, str) for m in modalities)):
        raise ValueError(f"modalities must be a list of names, None or 'stored', got {modalities!r}")
    for name, value in (("keyframes_only", keyframes_only), ("shuffle", shuffle), ("with_meta", with_meta)):
        if not isinstance(value, bool):
            raise ValueError(f"{name} must be True or False, got {value!r}")
    options = dict(num_frames=num_frames, clip_len=clip_len, frame_stride=frame_stride,
                   clip_start=clip_start, keyframes_only=keyframes_only,
                   resize=tuple(resize) if isinstance(resize, list) else resize,
                   crop=tuple(crop) if isinstance(crop, list) else crop, shuffle=shuffle,
                   shuffle_buffer=shuffle_buffer, seed=seed, rank=rank, world_size=world_size,
                   on_error=on_error, max_sample_bytes=max_sample_bytes, error_log=error_log,
                   with_meta=with_meta)
    refs = resolve_shards(source, split)
    return ClipDataset(refs, tuple(modalities) if modalities is not None else None, **options)
