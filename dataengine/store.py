"""Where a dataset lives: a local folder or an fsspec URL (s3://, gs://, file://, ...).

The build talks to a Store, never to paths: `publish_file` moves a finished local file to its
final name (a local rename after fsync; on an object store an upload to a temporary name, then a
server-side move, so readers never see a partial object under a final name), and
`write_atomic` does the same for small documents (records, manifest, resolved recipe).
Credentials and endpoints for remote stores come from the usual fsspec/cloud configuration
(e.g. AWS_ACCESS_KEY_ID, AWS_ENDPOINT_URL for s3fs).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from .errors import InputError
from .shards import atomic_write_bytes, fsync_dir, temp_name


class LocalStore:
    remote = False

    def __init__(self, root: str | Path):
        self.root = Path(root).resolve()

    @property
    def url(self) -> str:
        return str(self.root)

    def join(self, rel: str) -> str:
        return str(self.root / rel)

    def size(self, rel: str) -> int | None:
        p = self.root / rel
        return p.stat().st_size if p.is_file() else None

    def read_bytes(self, rel: str) -> bytes | None:
        p = self.root / rel
        return p.read_bytes() if p.is_file() else None

    def write_atomic(self, rel: str, data: bytes) -> None:
        (self.root / rel).parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(self.root / rel, data)

    def publish_file(self, local: Path, rel: str) -> None:
        final = self.root / rel
        if Path(local) != final:
            os.replace(local, final)
            fsync_dir(final.parent)

    def listdir(self, rel: str) -> list[str]:
        p = self.root / rel
        return sorted(x.name for x in p.iterdir()) if p.is_dir() else []

    def delete(self, rel: str) -> None:
        (self.root / rel).unlink(missing_ok=True)

    def exists(self) -> bool:
        return self.root.exists() and any(self.root.iterdir())

    def remove_all(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)

    def staging_dir(self, rel: str) -> Path:
        """Where a task writes files before publishing them: in place for a local store."""
        (self.root / rel).mkdir(parents=True, exist_ok=True)
        return self.root / rel


class FsspecStore:
    remote = True

    def __init__(self, url: str):
        try:
            import fsspec
        except ImportError as exc:  # pragma: no cover - fsspec ships with our dependencies
            raise InputError(f"{url}: remote stores need fsspec") from exc
        try:
            self.fs, self.path = fsspec.core.url_to_fs(url)
        except (ImportError, ValueError) as exc:
            raise InputError(f"{url}: no file system for this URL ({exc}); e.g. s3:// needs "
                             f"pip install 'tesseract-dataengine[remote]'") from exc
        self.url = url.rstrip("/")
        self.path = self.path.rstrip("/")

    def join(self, rel: str) -> str:
        return f"{self.url}/{rel}"

    def _p(self, rel: str) -> str:
        return f"{self.path}/{rel}"

    def size(self, rel: str) -> int | None:
        try:
            return int(self.fs.size(self._p(rel)))
        except FileNotFoundError:
            return None

    def read_bytes(self, rel: str) -> bytes | None:
        try:
            return self.fs.cat_file(self._p(rel))
        except FileNotFoundError:
            return None

    def write_atomic(self, rel: str, data: bytes) -> None:
        with tempfile.NamedTemporaryFile(delete=False) as f:
            f.write(data)
        try:
            self.publish_file(Path(f.name), rel)
        finally:
            Path(f.name).unlink(missing_ok=True)

    def publish_file(self, local: Path, rel: str) -> None:
        tmp = self._p(str(temp_name(Path(rel))))
        self.fs.put_file(str(local), tmp)
        self.fs.mv(tmp, self._p(rel))
        Path(local).unlink(missing_ok=True)

    def listdir(self, rel: str) -> list[str]:
        try:
            return sorted(p.rstrip("/").rsplit("/", 1)[-1] for p in self.fs.ls(self._p(rel), detail=False))
        except FileNotFoundError:
            return []

    def delete(self, rel: str) -> None:
        try:
            self.fs.rm_file(self._p(rel))
        except FileNotFoundError:
            pass

    def exists(self) -> bool:
        try:
            return bool(self.fs.ls(self.path, detail=False))
        except FileNotFoundError:
            return False

    def remove_all(self) -> None:
        if self.fs.exists(self.path):
            self.fs.rm(self.path, recursive=True)

    def staging_dir(self, rel: str) -> Path:
        return Path(tempfile.mkdtemp(prefix="dataengine-stage-"))


def make_store(location: str | Path) -> LocalStore | FsspecStore:
    text = str(location)
    if "://" in text and not text.startswith("file://"):
        return FsspecStore(text)
    return LocalStore(text[len("file://"):] if text.startswith("file://") else text)
