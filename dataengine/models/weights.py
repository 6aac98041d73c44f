"""Local weight folders for model-backed estimators: checked before loading (a clear error names
the missing folder or file; nothing is ever downloaded) and identified by content for provenance
and the cache (a weights swap under the same path is a different estimator)."""

from __future__ import annotations

import hashlib
from pathlib import Path

from ..errors import InputError

WEIGHT_FILES = ("model.safetensors", "diffusion_pytorch_model.safetensors", "pytorch_model.bin",
                "diffusion_pytorch_model.bin", "model.safetensors.index.json",
                "diffusion_pytorch_model.safetensors.index.json", "pytorch_model.bin.index.json")
_PROBE = 1 << 20   # bytes hashed at each end of a file: fast for multi-GB weights, still a swap detector


def check_folder(folder: str | Path, what: str, files: tuple[str, ...] = (),
                 subfolders: tuple[str, ...] = ()) -> Path:
    """The folder, after checking it has `files`, and weights + config in each of `subfolders`
    (or in itself when `subfolders` is empty)."""
    root = Path(folder).expanduser()
    if not root.is_dir():
        raise InputError(f"{what}: weights folder {root} does not exist (no downloads: put the "
                         f"model files there, e.g. with `huggingface-cli download ... --local-dir`)")
    for name in files:
        if not (root / name).is_file():
            raise InputError(f"{what}: {root / name} is missing")
    for sub in subfolders or ("",):
        d = root / sub
        if not d.is_dir():
            raise InputError(f"{what}: {d} is missing (the pipeline's {sub!r} component)")
        if sub in ("tokenizer", "scheduler"):
            continue
        if not (d / "config.json").is_file():
            raise InputError(f"{what}: {d / 'config.json'} is missing")
        if not any((d / w).is_file() for w in WEIGHT_FILES):
            raise InputError(f"{what}: no weights in {d} (expected one of {', '.join(WEIGHT_FILES)})")
    return root


def folder_identity(folder: str | Path) -> dict:
    """{"name": folder name, "sha256": digest of every file's relative name, size and ends}."""
    root = Path(folder).expanduser()
    h = hashlib.sha256()
    for f in sorted(p for p in root.rglob("*") if p.is_file() and not p.name.startswith(".")):
        size = f.stat().st_size
        h.update(f"{f.relative_to(root).as_posix()}:{size}".encode())
        with open(f, "rb") as fh:
            h.update(fh.read(_PROBE))
            if size > 2 * _PROBE:
                fh.seek(-_PROBE, 2)
                h.update(fh.read(_PROBE))
    return {"name": root.name, "sha256": h.hexdigest()[:16]}
