"""The base station's files, private from the start: directories 0700, files 0600 (created
with that mode, never written first and chmod-ed after, so no other user reads them even for a
moment). The data directory holds the database, the JWT key, the vehicles' Zenoh credentials
and the photos."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

DIR_MODE = 0o700
FILE_MODE = 0o600


def private_dir(path: Path) -> Path:
    """`path` and its missing parents made 0700 (existing ones are left as they are; mkdir's
    own `parents` would make them with the default mode)."""
    missing = [p for p in (path, *path.parents) if not p.exists()]
    for p in reversed(missing):
        with contextlib.suppress(FileExistsError):  # made meanwhile by another thread
            p.mkdir(mode=DIR_MODE)
    return path


def create_private(path: Path) -> None:
    """An empty 0600 file at `path` unless one is there (e.g. an SQLite database before the
    engine opens it: SQLite gives its -wal and -shm files the database's mode)."""
    private_dir(path.parent)
    with contextlib.suppress(FileExistsError):
        os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, FILE_MODE))


def write_private(path: Path, data: bytes, *, exclusive: bool = False) -> None:
    """`data` at `path`, mode 0600: atomically (a temporary file renamed over it), or with
    `exclusive` created once and never replaced (FileExistsError if it exists)."""
    private_dir(path.parent)
    if exclusive:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, FILE_MODE)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        return
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")  # mkstemp: 0600
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
