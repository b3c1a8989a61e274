"""Claims: one relume process at a time writes a path (an flock on ``.NAME.relume-lock`` beside it).

:func:`relume.io.atomic.check_output` claims an output before any work; a second writer gets one
error line naming the holder's pid instead of a race. :func:`claims` (a block) and
:func:`releasing_claims` (a decorator) give back every claim made inside however the work ends;
the rest are released at exit.
"""

from __future__ import annotations

import contextlib
import os
import threading
from pathlib import Path

from ..errors import InputError
from .durable import _parent

#: Locks this process holds: resolved target -> (fd, lock file, target, force of the check).
_LOCKS: dict[str, tuple[int, Path, Path, bool]] = {}
_LOCKS_GUARD = threading.RLock()
#: Keys claimed inside each open :func:`claims` block (innermost last).
_SCOPES: list[list[str]] = []


def _key(target: Path) -> str:
    return str(_parent(target).resolve() / target.name)


def _lock_path(target: Path) -> Path:
    return _parent(target) / f".{target.name}.relume-lock"


def _claim(target: Path, what: str, force: bool = False) -> None:
    """Hold the lock of ``target`` for this process (a no-op when already held).

    Raises
    ------
    InputError
        If the folder cannot be written (the lock file is the probe) or another process writes
        ``target`` now.
    """
    import fcntl

    key = _key(target)
    with _LOCKS_GUARD:
        if key in _LOCKS:
            return
        lock = _lock_path(target)
        for _ in range(20):  # retried only when the lock file was removed under us
            try:
                fd = os.open(str(lock), os.O_RDWR | os.O_CREAT, 0o666)
            except OSError as exc:
                raise InputError(f"{what} folder {str(_parent(target))!r} must be writable, "
                                 f"could not create a file there ({exc.strerror or exc})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                other = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
                os.close(fd)
                raise InputError(f"{what} {str(target)!r} must be written by one relume process at a time, "
                                 f"another one (pid {other}) is writing it now") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(str(lock)).st_ino
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
                _LOCKS[key] = (fd, lock, target, bool(force))
                if _SCOPES:
                    _SCOPES[-1].append(key)
                return
            os.close(fd)
        raise InputError(f"{what} {str(target)!r} must be written by one relume process at a time, its lock keeps changing")


def _release_key(key: str) -> None:
    with _LOCKS_GUARD:
        held = _LOCKS.pop(key, None)
    if held is not None:
        fd, lock = held[0], held[1]
        with contextlib.suppress(OSError):
            os.unlink(lock)
        os.close(fd)


def release(path) -> None:
    """Give up this process's claim on ``path`` (removes the lock file)."""
    _release_key(_key(Path(path)))


def _release_all() -> None:
    for key in list(_LOCKS):
        _release_key(key)


import atexit  # noqa: E402

atexit.register(_release_all)


@contextlib.contextmanager
def claims():
    """Release, on leaving, every claim :func:`check_output` made inside (what a command wraps its
    work in, so that a failed command leaves no lock behind in a long-lived process)."""
    _SCOPES.append([])
    try:
        yield
    finally:
        for key in _SCOPES.pop():
            _release_key(key)


def releasing_claims(fn):
    """Decorator: run ``fn`` inside :func:`claims` (a library job that checks its outputs first
    gives its locks back however it ends)."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with claims():
            return fn(*args, **kwargs)

    return wrapper


@contextlib.contextmanager
def _held(target: Path, what: str):
    """The lock of ``target`` for the duration (kept if this process already held it)."""
    key = _key(target)
    had = key in _LOCKS
    _claim(target, what)
    try:
        yield
    finally:
        if not had:
            _release_key(key)
