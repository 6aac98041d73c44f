"""A run folder's config.json as typed, bounded sections (pydantic), checked before anything is built.

A downloaded run folder is untrusted input: one field of it (a text-token count of 1e9, a height of
100000, a camera named ../../x) must not reach a tokenizer, an allocation or a path. Each run kind
declares its sections with `Strict` models (unknown keys refused, no str -> int coercion); `validate`
turns pydantic's errors into one InputError whose lines name the file and the field.
"""

from __future__ import annotations

import json
import math
from typing import Annotated, TypeVar

from pydantic import BaseModel, ConfigDict, Field, StringConstraints, ValidationError

from ..errors import InputError
from ..limits import clip, short_repr
from ..safe_yaml import format_loc

NAME = r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$"     # a name that may become a path or a key: no /, .., NUL
SafeName = Annotated[str, StringConstraints(pattern=NAME)]
MAX_ERRORS_SHOWN = 10

M = TypeVar("M", bound=BaseModel)


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


def Finite(default=..., **bounds):
    """A finite float within bounds (required unless a default is given)."""
    return Field(default, allow_inf_nan=False, **bounds)


def validate(model: type[M], data, where: str) -> M:
    """`model` from parsed JSON, or InputError: one line per problem, `where: a.b[2]: what`.
    No number anywhere may be NaN or inf (JSON's 1e400 parses as inf)."""
    loc = _non_finite(data)
    if loc is not None:
        raise InputError(f"{where}: {format_loc(loc)}: not a finite number")
    try:     # JSON mode: arrays are tuples there, and strict still refuses "3" for 3 and 1.5 for 1
        return model.model_validate_json(json.dumps(data))
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        lines = [_line(where, err) for err in errors[:MAX_ERRORS_SHOWN]]
        if len(errors) > MAX_ERRORS_SHOWN:
            lines.append(f"{where}: ... and {len(errors) - MAX_ERRORS_SHOWN} more problems")
        raise InputError("\n".join(lines)) from None


def _line(where: str, err: dict) -> str:
    loc = format_loc(tuple(p for p in err["loc"] if not str(p).startswith("function-")))
    got = err.get("input")
    got_text = "" if err["type"] == "missing" or isinstance(got, dict) else f" (got {short_repr(got)})"
    return f"{where}: {loc}: {clip(err['msg'], 300)}{got_text}"


def _non_finite(data) -> tuple | None:
    """The location of the first NaN or inf in nested lists and dicts, or None."""
    stack = [(data, ())]
    while stack:
        value, loc = stack.pop()
        if isinstance(value, float) and not math.isfinite(value):
            return loc
        if isinstance(value, dict):
            stack.extend((v, loc + (str(k),)) for k, v in value.items())
        elif isinstance(value, (list, tuple)):
            stack.extend((v, loc + (i,)) for i, v in enumerate(value))
    return None
