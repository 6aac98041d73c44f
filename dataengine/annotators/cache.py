"""A content-addressed cache of estimator results, so a rebuilt recipe does not recompute them.

Key: sha256 over the estimator family, its identity (name, version, weights identity, parameters,
without runtime-only options such as device and batch size) and the exact bytes, shapes and dtypes
of the inputs it reads. Values: one .npz per key (no pickles), written to a temporary name and
renamed, so a crash never leaves a partial entry under a final name. A corrupt entry is ignored
and overwritten.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

ENV_VAR = "DATAENGINE_CACHE"


def default_cache_dir() -> Path:
    return Path(os.environ.get(ENV_VAR) or Path.home() / ".cache" / "tesseract-dataengine")


def cache_key(family: str, identity: dict, runtime_params: tuple[str, ...],
              inputs: dict[str, np.ndarray]) -> str:
    ident = dict(identity)
    ident["params"] = {k: v for k, v in (identity.get("params") or {}).items()
                       if k not in runtime_params}
    h = hashlib.sha256()
    h.update(json.dumps([family, ident], sort_keys=True, default=str).encode())
    for name in sorted(inputs):
        arr = np.ascontiguousarray(inputs[name])
        h.update(f"{name}:{arr.dtype.str}:{arr.shape}".encode())
        h.update(memoryview(arr).cast("B"))
    return h.hexdigest()


class ResultCache:
    def __init__(self, root: str | Path | None = None):
        self.root = Path(root) if root else default_cache_dir()

    def _path(self, family: str, key: str) -> Path:
        return self.root / family / key[:2] / f"{key}.npz"

    def get(self, family: str, key: str) -> dict[str, np.ndarray] | None:
        path = self._path(family, key)
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                return {k: data[k] for k in data.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError):
            return None   # corrupt or foreign: recompute and overwrite

    def put(self, family: str, key: str, arrays: dict[str, np.ndarray]) -> None:
        path = self._path(family, key)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{key}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, **arrays)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
