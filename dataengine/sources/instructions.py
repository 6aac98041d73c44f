"""Instruction text (and optionally embodiment) for real episodes: a constant, a sidecar file next
to each input, or one CSV/JSONL index for a whole folder.

Index rows: `file` (the input's relative name, its file name, or its path relative to the index),
`instruction`, and optionally `embodiment` and `episode` (the episode number inside a file that
holds several, as MCAP logs may). A sidecar is `<input>.txt` (the text) or `<input>.json`
(`{"instruction": ..., "embodiment": ...}`); a frame folder may also hold `instruction.txt`.
"""

from __future__ import annotations

import csv
import json
from functools import lru_cache
from pathlib import Path

from pydantic import Field

from ..errors import InputError
from .base import SourceParams
from .inputs import InputItem


class InstructionOptions(SourceParams):
    instruction: str = Field("", description="instruction for every episode; with instruction_file, "
                             "the fallback for inputs it does not list (else those are errors)")
    instruction_file: str | None = Field(
        None, description="'sidecar' (<input>.txt/.json next to each input) or a CSV/JSONL index path")
    embodiment: str = Field("", description="robot name for the prompt '[instruction] [robot name]'")


def lookup_instruction(opts: InstructionOptions, item: InputItem, episode_in_file: int | None = None
                       ) -> tuple[str, str]:
    """(instruction, embodiment) for one input; InputError when a named file or row is missing."""
    if opts.instruction_file is None:
        return opts.instruction, opts.embodiment
    try:
        if opts.instruction_file == "sidecar":
            found = _sidecar(item.path)
        else:
            found = _from_index(Path(opts.instruction_file), item, episode_in_file)
    except _NotListed:
        if not opts.instruction:  # no fallback text: a missing entry is an input error
            raise
        found = {}
    return found.get("instruction") or opts.instruction, found.get("embodiment") or opts.embodiment


class _NotListed(InputError):
    """An input has no sidecar or index row (falls back to `instruction` when that is set)."""


def _sidecar(path: Path) -> dict:
    stem = path.with_suffix("") if path.is_file() else path
    candidates = [stem.with_name(stem.name + ".json"), stem.with_name(stem.name + ".txt")]
    if path.is_dir():
        candidates += [path / "instruction.json", path / "instruction.txt"]
    for c in candidates:
        if c.is_file():
            text = c.read_text(encoding="utf-8")
            if c.suffix == ".txt":
                return {"instruction": text.strip()}
            try:
                data = json.loads(text)
            except ValueError as exc:
                raise InputError(f"{c}: sidecar is not valid JSON ({exc})") from exc
            return {k: str(v) for k, v in data.items() if k in ("instruction", "embodiment")}
    raise _NotListed(f"{path}: no instruction sidecar (looked for "
                     f"{', '.join(c.name for c in candidates)})")


def _from_index(index: Path, item: InputItem, episode_in_file: int | None) -> dict:
    rows = _read_index(str(index))
    names = {item.name, item.path.name, _rel(item.path, index.parent)}
    for row in rows:
        if row.get("file") in names and (episode_in_file is None or row.get("episode") in
                                         (None, "", str(episode_in_file), episode_in_file)):
            return row
    where = item.name if episode_in_file is None else f"{item.name} episode {episode_in_file}"
    raise _NotListed(f"{index}: no row for {where} (column 'file' should name it)")


@lru_cache(maxsize=8)
def _read_index(index: str) -> list[dict]:
    path = Path(index)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{path}: cannot read instruction index ({exc.strerror})") from exc
    if path.suffix.lower() in (".jsonl", ".ndjson"):
        rows = []
        for n, line in enumerate(text.splitlines(), 1):
            if line.strip():
                try:
                    rows.append(json.loads(line))
                except ValueError as exc:
                    raise InputError(f"{path}: line {n}: not valid JSON ({exc})") from exc
    else:
        rows = list(csv.DictReader(text.splitlines()))
    if rows and ("file" not in rows[0] or "instruction" not in rows[0]):
        raise InputError(f"{path}: an instruction index needs columns 'file' and 'instruction'")
    return rows


def _rel(path: Path, base: Path) -> str:
    try:
        return path.relative_to(base.resolve()).as_posix()
    except ValueError:
        return path.name
