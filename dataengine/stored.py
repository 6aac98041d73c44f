"""Stored samples, decoded, in stored order: the first K or exactly the named keys. The reading side
shared by `inspect`, `export` and anything else that walks a dataset sample by sample (training
code streams through `open_dataset` instead)."""

from __future__ import annotations

from typing import Iterator, Sequence

from .errors import FormatError, InputError, ShardError
from .format import decode_sample
from .loader import resolve_shards
from .shards import iter_tar_samples
from .verify_values import value_problems

DEFAULT_SAMPLES = 4


def iter_samples(source, samples: int | None = DEFAULT_SAMPLES,
                 keys: Sequence[str] | None = None) -> Iterator[dict]:
    """Decoded samples in stored order: the first `samples`, or exactly those with `keys`
    (InputError naming the missing keys if any is not in the dataset)."""
    wanted = list(keys) if keys else None
    found: set[str] = set()
    count = 0
    for ref in resolve_shards(source):
        read = 0
        for key, members in iter_tar_samples(ref.url):
            read += 1
            if wanted is not None and key not in wanted:
                continue
            yield _checked(decode_sample(members, f"{ref.url}: sample {key!r}", key=key),
                           f"{ref.url}: sample {key!r}")
            found.add(key)
            count += 1
            if (wanted is None and samples is not None and count >= samples) or \
                    (wanted is not None and found == set(wanted)):
                return
        if ref.samples is not None and read != ref.samples:   # read to its end: a short shard
            raise ShardError(f"{ref.url}: shard ends after {read} samples, the manifest lists "
                             f"{ref.samples} (truncated or replaced?)")
    if wanted is not None and found != set(wanted):
        missing = [k for k in wanted if k not in found]
        raise InputError(f"{source}: no samples with keys {missing}")


def _checked(sample: dict, where: str) -> dict:
    """The sample, unless `verify` would call its values bad (the loader refuses the same)."""
    problems = value_problems(sample, where)
    if problems:
        raise FormatError(problems[0])
    return sample
