"""Writing files so that a failure leaves nothing half-written (DESIGN.md, CLI conventions).

Every output goes to a temporary file beside its target, is flushed and fsynced, then renamed over
the target (atomic on POSIX), and the folder is fsynced so the rename itself survives a crash.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path

import numpy as np


def fsync_dir(path: Path) -> None:
    """fsync a folder, so that a rename into it is durable (no-op where folders cannot be opened)."""
    try:
        fd = os.open(str(path), os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_open(path):
    """Yield a binary file handle; on success it becomes ``path`` (fsync, rename, fsync the folder)."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~current_umask())  # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(parent)


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` at ``path`` atomically (see :func:`atomic_open`)."""
    with atomic_open(path) as fh:
        fh.write(data)


def atomic_save_npz(path, **arrays) -> None:
    """``np.savez`` at ``path``, atomically, streamed to the temporary file."""
    with atomic_open(path) as fh:
        np.savez(fh, **arrays)


def atomic_write_json(path, obj) -> None:
    """JSON (indented, newline-terminated) at ``path``, atomically."""
    atomic_write_bytes(path, (json.dumps(obj, indent=1) + "\n").encode())


@contextlib.contextmanager
def atomic_output(path):
    """Yield a temporary path beside ``path`` (same suffix) for writers that take a file name;
    rename it to ``path`` on success. On any exception nothing appears at ``path``.
    """
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=f".tmp{p.suffix}", dir=parent)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~current_umask())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def current_umask() -> int:
    """The process's umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
