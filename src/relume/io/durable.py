"""Durable file-system steps: fsync, removal, temporary names beside a target and their leftovers,
and atomic writes of relume's internal files (a session's data, caches).

The base of :mod:`relume.io.atomic` (outputs a user names) and :mod:`relume.io.markers`: a file
written here appears whole or not at all (temporary file, fsync, rename, fsync of the folder), but
carries no marker and takes no lock.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
from pathlib import Path

import numpy as np

# ---- small file-system helpers ----------------------------------------------------------------

def current_umask() -> int:
    """The process's umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def fsync_dir(path) -> None:
    """fsync a folder, so that a rename into it is durable (no-op where folders cannot be opened)."""
    try:
        fd = os.open(str(path), os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_tree(path: Path) -> None:
    """fsync a file, or every file and folder of a tree (a Zarr store), so a commit is durable."""
    if not path.is_dir():
        fd = os.open(str(path), os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        return
    for root, dirs, files in os.walk(path):
        for name in files:
            _fsync_tree(Path(root) / name)
        fsync_dir(root)


def _remove(path: Path) -> None:
    """Remove a file, symlink or folder tree (missing is fine)."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
        if path.exists():  # pragma: no cover - a file appeared inside while deleting
            shutil.rmtree(path)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def _parent(p: Path) -> Path:
    return p.parent if str(p.parent) else Path(".")


def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this machine (a zombie counts as dead)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except (OSError, IndexError):
        return True


def _tmp_name(target: Path, suffix: str = "") -> Path:
    """A fresh temporary name beside ``target``: ``.NAME.relume-tmp.<pid>.<random>`` + ``suffix``."""
    return _parent(target) / f".{target.name}.relume-tmp.{os.getpid()}.{secrets.token_hex(4)}{suffix}"


def _aside_name(target: Path, what: str = "old") -> Path:
    return _parent(target) / f".{target.name}.relume-{what}.{os.getpid()}"


def _leftovers(target: Path) -> list[tuple[Path, str, int]]:
    """``(path, what, pid)`` of every temporary or aside of ``target`` in its folder."""
    prefix = f".{target.name}.relume-"
    out = []
    try:
        names = os.listdir(_parent(target))
    except OSError:
        return out
    for name in names:
        if not name.startswith(prefix):
            continue
        what, _, rest = name[len(prefix):].partition(".")
        pid = rest.split(".", 1)[0]
        if what in ("tmp", "old", "new", "aside") and pid.isdigit():
            out.append((_parent(target) / name, what, int(pid)))
    return out


# ---- internal files (session data, caches): atomic, no marker ------------------------------------

@contextlib.contextmanager
def atomic_open(path):
    """Yield a binary file handle; on success it becomes ``path`` (fsync, rename, fsync the folder).

    For files relume keeps inside its own folders (a session's data): no marker, no lock. The
    temporary is ``.NAME.relume-tmp.<pid>.<random>.tmp``; those of dead processes are removed.
    """
    path = Path(path)
    parent = _parent(path)
    for entry, what, pid in _leftovers(path):
        if what == "tmp" and not _alive(pid):
            _remove(entry)
    tmp = _tmp_name(path, ".tmp")
    fd = os.open(str(tmp), os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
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

    No marker and no check: for internal files. Outputs a user names go through :func:`publish`.
    """
    p = Path(path)
    tmp = _tmp_name(p, p.suffix)
    try:
        yield str(tmp)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
