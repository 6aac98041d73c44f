"""Weight folders checked with the layout spelled out: the error names the folder and every file
the loader will look for, so a wrong `--set depth.weights=DIR` is fixed in one try."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..models.weights import WEIGHT_FILES, check_folder

NO_WEIGHTS = ("tokenizer", "scheduler")   # pipeline components with config files but no weights


def expected_layout(files: tuple[str, ...], subfolders: tuple[str, ...]) -> str:
    weights = f"one of {', '.join(WEIGHT_FILES[:3])}, ..."
    if not subfolders:
        return f"config.json, {''.join(f + ', ' for f in files)}and the weights ({weights})"
    parts = [f"{s}/" if s in NO_WEIGHTS else f"{s}/ (config.json + weights)" for s in subfolders]
    return f"{', '.join(files)} and the components {', '.join(parts)}; weights are {weights}"


def check_weights(folder: str | Path, what: str, files: tuple[str, ...] = (),
                  subfolders: tuple[str, ...] = ()) -> Path:
    """check_folder, with the expected layout added to its error."""
    try:
        return check_folder(folder, what, files, subfolders)
    except InputError as exc:
        raise InputError(f"{exc}; expected in {Path(folder).expanduser()}: "
                         f"{expected_layout(files, subfolders)} (as save_pretrained writes them)") from None
