"""Weighted mixtures of datasets (the paper trains on synthetic RLBench clips with exact geometry
and real RT-1 / Bridge videos with estimated geometry, at several resolutions).

    mix = open_mixture([open_dataset(a, ...), open_dataset(b, ...)], weights=[3, 1], seed=0)

Semantics (per epoch, rank and DataLoader worker; deterministic per seed):
- an epoch is `length` draws (default: the sum of the members' lengths on this rank); each draw
  picks member i with probability w_i / sum(w) from a generator seeded by (seed, epoch, rank,
  worker) and takes that member's next sample;
- each member streams its own samples exactly once per member epoch in its own order (its split
  over ranks and workers, shuffle and options as `open_dataset` documents); a member that runs out
  starts its next member epoch, so a small, heavily weighted dataset repeats and a large, lightly
  weighted one is not exhausted: weights are sampling rates, not sizes;
- members keep their own frame counts and sizes: batch them with a bucketing collate (items of one
  shape per batch) when they differ.
"""

from __future__ import annotations

import math
from typing import Any, Iterator, Sequence

import numpy as np
from torch.utils.data import IterableDataset, get_worker_info

from .loader import ClipDataset
from .seeds import derive_seed


class MixtureDataset(IterableDataset):
    def __init__(self, members: Sequence[ClipDataset], weights: Sequence[float], seed: int = 0,
                 length: int | None = None):
        super().__init__()
        if not members or len(members) != len(weights):
            raise ValueError(f"a mixture needs one weight per member: {len(members)} members, "
                             f"{len(weights)} weights")
        if any(not isinstance(w, (int, float)) or not math.isfinite(w) or w < 0 for w in weights) \
                or sum(weights) <= 0:
            raise ValueError(f"mixture weights must be finite, >= 0 and not all 0, got {list(weights)}")
        if length is not None and (not isinstance(length, int) or length < 1):
            raise ValueError(f"length must be a positive integer, got {length!r}")
        self.members, self.seed, self.length = list(members), seed, length
        self.p = np.asarray(weights, np.float64) / float(sum(weights))
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return self.length if self.length is not None else sum(len(m) for m in self.members)

    def __iter__(self) -> Iterator[dict[str, Any]]:
        info = get_worker_info()
        workers, wid = (info.num_workers, info.id) if info else (1, 0)
        rank, _ = self.members[0]._rank_world()
        draws = len(self) * (wid + 1) // workers - len(self) * wid // workers   # this worker's share
        rng = np.random.default_rng(derive_seed(self.seed, "mixture", self.epoch, rank, wid))
        streams = [_Repeating(m, self.epoch) for m in self.members]
        for i in rng.choice(len(self.members), size=draws, p=self.p):
            item = streams[i].next()
            item["mixture_member"] = int(i)
            yield item


class _Repeating:
    """A member's samples, member epoch after member epoch (epoch k of the mixture starts the
    member at its epoch k * 1000, so mixture epochs never replay each other's member order)."""

    def __init__(self, member: ClipDataset, mixture_epoch: int):
        self.member, self.epoch, self.it = member, mixture_epoch * 1000, None

    def next(self) -> dict:
        for _ in range(2):
            if self.it is None:
                self.member.set_epoch(self.epoch)
                self.it = iter(self.member)
            try:
                return next(self.it)
            except StopIteration:
                self.it, self.epoch = None, self.epoch + 1
        raise ValueError("a mixture member yields no samples on this rank/worker "
                         "(an empty split, or fewer samples than workers)")


def open_mixture(members: Sequence[ClipDataset], weights: Sequence[float], seed: int = 0,
                 length: int | None = None) -> MixtureDataset:
    """A weighted mixture of opened datasets (module docstring for the sampling semantics)."""
    return MixtureDataset(members, weights, seed, length)
