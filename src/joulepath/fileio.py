"""Writing results so that nothing is lost: atomic replacement, writability checks before work, directory locks.

Every file the project writes as a result (checkpoints, shards, manifests, per-problem results, reports, terrains)
goes through `atomic_path` or one of the `write_*` helpers: the data goes to a temporary file in the destination's
own directory, is flushed and fsynced, and is then renamed onto the destination (``os.replace``, atomic on POSIX).
A write that fails or is killed part-way leaves the previous file untouched and no temporary behind (a kill -9 can
leave a ``.<name>.*.tmp`` file, never a damaged destination).

`DirectoryLock` is an OS lock (``fcntl.flock``) on ``DIR/.joulepath.lock``: the kernel drops it when the process
dies, so a killed run leaves no stale lock, and a second run on the same directory gets a one-line error.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from joulepath.errors import JoulepathError

_UMASK = os.umask(0)
os.umask(_UMASK)


class OutputError(JoulepathError):
    """An output path cannot be written (a directory, read-only, missing parent, full disk) or is locked."""


def _describe(exc: OSError, path: Path) -> str:
    if exc.errno == errno.ENOSPC:
        return f"{path}: no space left on the device; nothing was overwritten"
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return f"{path}: not writable ({exc.strerror})"
    return f"{path}: cannot write ({exc.strerror or exc})"


def _fsync_dir(directory: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | Path, *, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on normal exit, fsync it and rename it onto `path`.

    For writers that want a file name (``torch.save``, ``pyarrow.parquet.write_table``, rasterio, laspy).
    On an exception the temporary file is removed and `path` is left as it was. `suffix` (default: `path`'s own
    suffix) is kept on the temporary name for writers that choose the format by extension.
    OSError (full disk, permissions) becomes `OutputError` naming `path`.
    """
    path = Path(path)
    check_writable(path)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=(path.suffix if suffix is None else suffix)
                                    + ".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # as a plain open() would have made it, not mkstemp's 0600
        yield tmp
        with open(tmp, "rb+") as f:
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except OSError as exc:
        raise OutputError(_describe(exc, path)) from exc
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Atomically replace `path` with `data`. Returns `path`."""
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(data)
    return path


def write_text(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Atomically replace `path` with `text`. Returns `path`."""
    return write_bytes(path, text.encode(encoding))


def write_json(path: str | Path, obj: Any, *, indent: int | None = 1, sort_keys: bool = False) -> Path:
    """Atomically replace `path` with the JSON of `obj` and a final newline (NaN is refused: not JSON)."""
    return write_text(path, json.dumps(obj, indent=indent, sort_keys=sort_keys, allow_nan=False) + "\n")


def check_writable(path: str | Path) -> Path:
    """Raise `OutputError` unless a file can be created or replaced at `path`: its parent exists and is a writable
    directory, and `path` itself is not a directory. Call it before long work, so a bad ``--out`` fails at once."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise OutputError(f"{path}: is a directory, expected a file name")
    if not parent.exists():
        raise OutputError(f"{path}: the directory {parent} does not exist")
    if not parent.is_dir():
        raise OutputError(f"{path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise OutputError(f"{path}: not writable")
    return path


def check_writable_dir(directory: str | Path) -> Path:
    """Raise `OutputError` unless `directory` exists as a writable directory or can be created (its nearest existing
    ancestor is a writable directory). Creates nothing."""
    directory = Path(directory)
    if directory.exists():
        if not directory.is_dir():
            raise OutputError(f"{directory}: exists and is not a directory")
        if not os.access(directory, os.W_OK | os.X_OK):
            raise OutputError(f"{directory}: not writable")
        return directory
    ancestor = directory.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir() or not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputError(f"{directory}: cannot be created ({ancestor} is not a writable directory)")
    return directory


class DirectoryLock:
    """Exclusive, non-blocking ``flock`` on ``directory/.joulepath.lock`` for the life of a run.

    Use as a context manager. A second holder gets `OutputError` ("… is in use by another joulepath run, pid N").
    The kernel releases the lock when the holder's process ends, however it ends, so no stale lock survives a kill.
    """

    NAME = ".joulepath.lock"

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        self._fd: int | None = None

    def __enter__(self) -> DirectoryLock:
        self.directory.mkdir(parents=True, exist_ok=True)
        lock = self.directory / self.NAME
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise OutputError(f"{self.directory}: in use by another joulepath run (pid {holder})") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None
