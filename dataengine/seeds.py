"""Deterministic seed derivation: every unit of work gets a seed from (recipe seed, names, index)."""

import hashlib


def derive_seed(*parts: object) -> int:
    """A 63-bit seed from any sequence of str/int parts; stable across processes and platforms.

    Python's hash() is salted per process, so we hash the parts' text with sha256 instead.
    """
    text = "\x1f".join(str(p) for p in parts).encode("utf-8")
    return int.from_bytes(hashlib.sha256(text).digest()[:8], "little") >> 1


def unit_interval(*parts: object) -> float:
    """A deterministic float in [0, 1) from the parts (used to assign episodes to splits)."""
    return derive_seed(*parts) / float(1 << 63)
