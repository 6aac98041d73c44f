"""Reading a safetensors file's header before trusting the file: a checkpoint may be truncated,
zero bytes, a header claiming gigabytes, a sparse file of holes or another model's weights.

The layout (https://github.com/huggingface/safetensors): 8 bytes little-endian header length N,
N bytes of JSON {name: {"dtype", "shape", "data_offsets": [begin, end]}, "__metadata__": {...}},
then the tensors' bytes. `read_header` checks every entry and that the tensors cover the data area
exactly (no overlap, no gap, nothing after), reading only the header; `check_tensors` compares the
names, shapes and dtypes with what the model expects. Only then is the file loaded, so what
loading allocates is what the expected tensors hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from ..limits import short_repr
from ..safe_json import load_json

MAX_HEADER_BYTES = 100 << 20     # the safetensors library's own limit
ITEM_BYTES = {"BOOL": 1, "U8": 1, "I8": 1, "F8_E4M3": 1, "F8_E5M2": 1, "I16": 2, "U16": 2, "F16": 2,
              "BF16": 2, "I32": 4, "U32": 4, "F32": 4, "I64": 8, "U64": 8, "F64": 8}
TORCH_NAMES = {"bool": "BOOL", "uint8": "U8", "int8": "I8", "int16": "I16", "float16": "F16",
               "bfloat16": "BF16", "int32": "I32", "float32": "F32", "int64": "I64", "float64": "F64"}
SHOWN = 3                        # names listed in an error (a wrong file may have thousands)


@dataclass(frozen=True)
class TensorEntry:
    dtype: str                   # safetensors' name: F32, BF16, U8, ...
    shape: tuple[int, ...]


def dtype_name(dtype) -> str:
    """A torch dtype's safetensors name (torch.float32 -> "F32")."""
    return TORCH_NAMES.get(str(dtype).removeprefix("torch."), str(dtype))


def read_header(path: Path) -> dict[str, TensorEntry]:
    """The tensors a safetensors file holds, checked against its size; InputError naming the file."""
    path = Path(path)
    size = path.stat().st_size
    if size < 8:
        raise InputError(f"{path}: {size} bytes, truncated (a safetensors file starts with an 8-byte "
                         "header length)")
    with open(path, "rb") as f:
        n = int.from_bytes(f.read(8), "little")
        if n < 2 or n > MAX_HEADER_BYTES or 8 + n > size:
            raise InputError(f"{path}: header length {n} bytes in a {size}-byte file (at most "
                             f"{MAX_HEADER_BYTES} and within the file): truncated or not a safetensors file")
        raw = f.read(n)
    try:
        header = load_json(raw.rstrip(b" "), f"{path} header")
    except ValueError as exc:
        raise InputError(str(exc)) from None
    if not isinstance(header, dict):
        raise InputError(f"{path}: header is not a JSON object")
    header.pop("__metadata__", None)
    entries, spans = {}, []
    for name, entry in header.items():
        entries[name], span = _entry(path, name, entry)
        spans.append((span, name))
    _check_coverage(path, sorted(spans), size - 8 - n)
    return entries


def _entry(path: Path, name: str, entry) -> tuple[TensorEntry, tuple[int, int]]:
    where = f"{path}: tensor {short_repr(name)}"
    if not isinstance(entry, dict) or set(entry) != {"dtype", "shape", "data_offsets"}:
        raise InputError(f"{where}: expected {{dtype, shape, data_offsets}}, got {short_repr(entry)}")
    dtype, shape, offsets = entry["dtype"], entry["shape"], entry["data_offsets"]
    if dtype not in ITEM_BYTES:
        raise InputError(f"{where}: unknown dtype {short_repr(dtype)}")
    if not isinstance(shape, list) or not all(type(d) is int and d >= 0 for d in shape):
        raise InputError(f"{where}: shape {short_repr(shape)} is not a list of sizes")
    if not (isinstance(offsets, list) and len(offsets) == 2 and all(type(o) is int for o in offsets)
            and 0 <= offsets[0] <= offsets[1]):
        raise InputError(f"{where}: data_offsets {short_repr(offsets)} are not [begin, end]")
    nbytes = math.prod(shape) * ITEM_BYTES[dtype]
    if offsets[1] - offsets[0] != nbytes:
        raise InputError(f"{where}: {dtype} {shape} is {nbytes} bytes, its data_offsets span "
                         f"{offsets[1] - offsets[0]}")
    return TensorEntry(dtype, tuple(shape)), (offsets[0], offsets[1])


def _check_coverage(path: Path, spans: list, data_bytes: int) -> None:
    """The tensors tile the data area: each begins where the previous ended, the last at its end."""
    end = 0
    for (begin, stop), name in spans:
        if begin != end:
            raise InputError(f"{path}: tensor {short_repr(name)} begins at byte {begin} of the data, "
                             f"expected {end} (overlapping or missing data)")
        end = stop
    if end != data_bytes:
        raise InputError(f"{path}: the file holds {data_bytes} bytes of tensor data, its header "
                         f"describes {end} ({'truncated' if data_bytes < end else 'bytes past the last tensor'})")


def check_tensors(path: Path, found: dict[str, TensorEntry], expected: dict[str, TensorEntry],
                  subset: bool = False) -> None:
    """The file holds the expected tensors (all of them, or with `subset` any of them), each of the
    expected shape and dtype; InputError naming the file and the first differences."""
    unknown = sorted(set(found) - set(expected))
    missing = [] if subset else sorted(set(expected) - set(found))
    if unknown or missing:
        parts = [f"{len(v)} {what} ({', '.join(map(short_repr, v[:SHOWN]))}{', ...' if len(v) > SHOWN else ''})"
                 for what, v in (("unexpected tensors", unknown), ("missing tensors", missing)) if v]
        raise InputError(f"{path}: {'; '.join(parts)}: not a checkpoint of this model (another preset or config?)")
    wrong = [n for n in sorted(found) if found[n] != expected[n]]
    if wrong:
        n = wrong[0]
        raise InputError(f"{path}: {len(wrong)} tensors differ from the model's, e.g. {short_repr(n)}: "
                         f"{found[n].dtype} {list(found[n].shape)}, the model has {expected[n].dtype} "
                         f"{list(expected[n].shape)} (another preset or config?)")


def entries_of(state: dict) -> dict[str, TensorEntry]:
    """The expected entries of a state dict (real or on the meta device)."""
    return {k: TensorEntry(dtype_name(v.dtype), tuple(v.shape)) for k, v in state.items()}
