"""JSON from untrusted bytes (meta.json members, manifests): bounded nesting, finite numbers.

Python's json parser recurses once per nesting level: `[[[[...` a few thousand deep raises
RecursionError (not ValueError), and a value that survives parsing can still crash later
consumers (json.dumps, numpy). Nesting is measured before parsing, in one pass over the bytes.
"""

from __future__ import annotations

import json
import re
from typing import Any

MAX_DEPTH = 32          # our documents nest at most ~6 levels (manifest -> sources -> params -> ...)
_BRACKETS = re.compile(rb'"(?:[^"\\]|\\.)*"|[\[\]{}]')   # strings skipped: brackets inside them are text


def nesting_depth(data: bytes) -> int:
    """Deepest bracket nesting of a JSON text (strings ignored)."""
    depth = deepest = 0
    for m in _BRACKETS.finditer(data):
        tok = m.group()
        if tok in (b"[", b"{"):
            depth += 1
            deepest = max(deepest, depth)
        elif tok in (b"]", b"}"):
            depth -= 1
    return deepest


def _reject_constant(name: str):
    raise ValueError(f"non-finite number {name} (JSON has no NaN or Infinity)")


def load_json(data: bytes | str, what: str, max_depth: int = MAX_DEPTH) -> Any:
    """Parse JSON or raise ValueError naming `what`: invalid text, nesting deeper than max_depth,
    NaN / Infinity literals (Python's json accepts them by default)."""
    raw = data.encode() if isinstance(data, str) else bytes(data)
    depth = nesting_depth(raw)
    if depth > max_depth:
        raise ValueError(f"{what} nests {depth} levels deep, more than the {max_depth} allowed")
    try:
        return json.loads(raw, parse_constant=_reject_constant)
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise ValueError(f"{what} is not valid JSON ({exc})") from exc
