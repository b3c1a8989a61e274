"""Outputs that never destroy what relume did not write and never appear half-written (issue 13).

One mechanism for every file and folder a command writes (docs/architecture.md, "CLI conventions"; docs/reliability.md):

- :func:`check_output` runs *before* any work. It refuses a missing or unwritable output folder,
  ``.``, ``/``, the home folder, a parent of the working folder, an input of the same command
  (symlinks resolved), and, unless ``force``, an existing path that is not a relume output of the
  same kind. It cleans what killed writers left there (:func:`recover`) and claims the path
  (a lock, so that a second writer gets one error line instead of a race).
- :func:`publish` yields a temporary path beside the target, ``.NAME.relume-tmp.<pid>.<random>``
  plus the target's suffix; the writer makes a file or a folder there. On success it marks the
  output (below), fsyncs it, and replaces the target (:func:`commit`); on any exception the
  temporary is removed and the target is untouched.
- :func:`publish_frames` does the same for a numbered sequence (``f_%04d.png``).

What counts as a relume output of a kind, and what inside a relume folder is foreign:
:mod:`relume.io.markers`; claims (locks): :mod:`relume.io.claims`; fsync, temporaries and
internal files: :mod:`relume.io.durable`.

Replacing (:func:`commit`)
--------------------------
A file over a file is one ``os.replace``: the path always holds the old or the new. Otherwise the
old is renamed aside to ``.NAME.relume-old.<pid>``, the new renamed in, the folder fsynced, the aside
deleted. SIGKILL between the two renames leaves the path empty and the old whole aside; the next
:func:`check_output` or :func:`publish` of that path, and :func:`check_output` of a command that
reads it, rename it back (:func:`recover`). Temporaries and asides whose process is dead are removed
the same way. Ctrl-C (SIGINT, SIGTERM) during a commit is held until the commit is done.

Limits: the pid in a name is only meaningful on one machine (a folder shared by several machines
may see a live writer's temporary as stale); flock locks need a local or NFSv4 file system.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import signal
import threading
from pathlib import Path

from ..errors import InputError, require
from .claims import _LOCKS, _claim, _held, _key, release
from .durable import (_aside_name, _fsync_tree, _leftovers, _parent, _remove, _tmp_name, atomic_open,  # noqa: F401
                      atomic_output, atomic_save_npz, atomic_write_bytes, atomic_write_json, current_umask, fsync_dir)
from .markers import KINDS, foreign_entry, is_output, mark, output_kind


# ---- recovery ---------------------------------------------------------------------------------

def recover(path) -> None:
    """Clean up after writers of ``path`` that were killed (dead pid): restore an old output left
    aside when nothing is at the path, delete it when the new one is in, delete temporaries, and
    finish or undo a numbered sequence's commit (:func:`publish_frames`).

    Safe to call at any time: it acts only under the path's lock, and does nothing while another
    process holds it. A writer holds the lock from its check to its commit, so once this process
    holds it, every leftover of another pid is a dead writer's, also where the pid in its name now
    belongs to another live process (:func:`_stale_leftovers`).
    """
    p = Path(path)
    if not _stale_leftovers(p):
        return
    try:
        with _held(p, "output"):
            _recover_locked(p, _stale_leftovers(p))
    except InputError:  # a live writer holds the path: it will finish (or be recovered later)
        return


def _stale_leftovers(p: Path) -> list[tuple[Path, str, int]]:
    """Leftovers of ``p`` that are not this process's own (to be judged under the path's lock)."""
    return [x for x in _leftovers(p) if x[2] != os.getpid()]


def recover_before_read(path) -> None:
    """:func:`recover` for a loader: put back an output that a killed writer left aside, so a read
    finds the old (or the new) whole; a folder the reader may not write to is left as it is.
    """
    try:
        recover(path)
    except OSError:  # read-only folder or medium: nothing can be restored, the loader reports what it finds
        return


def _recover_locked(p: Path, left) -> None:
    by = {}
    for entry, what, pid in left:
        by.setdefault(pid, {})[what] = entry
    parent = _parent(p)
    for pid, entries in sorted(by.items()):
        if "new" in entries:  # a numbered sequence's complete new set: roll the commit forward
            _roll_frames_forward(p, entries["new"], entries.get("aside"), entries.get("old") or _aside_name_pid(p, "old", pid))
            entries.pop("aside", None)
            entries.pop("old", None)
        elif "aside" in entries:  # old frames were being moved aside, no new set: move them back
            for f in sorted(entries["aside"].iterdir()):
                os.replace(f, parent / f.name)
            fsync_dir(parent)
            _remove(entries["aside"])
        if "old" in entries:
            if is_frame_pattern(p.name) or os.path.lexists(p):
                _remove(entries["old"])
            else:  # killed between the two renames: the old output is whole, put it back
                os.rename(entries["old"], p)
                fsync_dir(parent)
        if "tmp" in entries:
            _remove(entries["tmp"])
        for entry, what, epid in left:  # several temporaries of one pid
            if epid == pid and what == "tmp":
                _remove(entry)


def _aside_name_pid(target: Path, what: str, pid: int) -> Path:
    return _parent(target) / f".{target.name}.relume-{what}.{pid}"


# ---- protected paths and inputs -----------------------------------------------------------------

def _resolved(p) -> Path:
    return Path(os.path.abspath(p)).resolve()


def _protected(p: Path) -> str | None:
    """Why ``p`` may never be replaced (even with --force), or None."""
    r = _resolved(p)
    cwd = Path.cwd().resolve()
    if r == Path(r.anchor):
        return "the root folder"
    with contextlib.suppress(RuntimeError, KeyError):
        if r == Path.home().resolve():
            return "the home folder"
    if r == cwd:
        return "the working folder"
    if cwd.is_relative_to(r):
        return "a parent of the working folder"
    return None


def _conflict(out: Path, inputs, *, frames: bool = False) -> str | None:
    """The input ``out`` would destroy or alter: the same path, a folder holding it, a path inside
    an input folder (a store, a capture session, a report), or, for a frame pattern (``frames``), a
    frame the pattern names."""
    r = _resolved(out)
    frame = _frame_matcher(r) if frames else None
    for item in inputs:
        label, value = item if isinstance(item, tuple) else (None, item)
        if value is None or str(value) == "":
            continue
        ri = _resolved(value)
        name = label or repr(str(value))
        if ri == r:
            return f"the same path as the input {name}"
        if ri.is_relative_to(r):
            return f"a folder holding the input {name}"
        if r.is_relative_to(ri) and ri.is_dir():
            return f"inside the input folder {name}"
        if frame is not None and ri.parent == r.parent and frame(ri.name):
            return f"a pattern naming the input {name}"
    return None


def _frame_matcher(pattern: Path):
    """``name -> bool``: whether ``name`` is ``pattern % k`` for an integer ``k >= 0`` (:func:`frame_files`)."""
    m = FRAME_FIELD.search(pattern.name)
    if m is None:
        return None
    head, tail = pattern.name[:m.start()], pattern.name[m.end():]
    rx = re.compile(re.escape(head) + r"(\d+)" + re.escape(tail) + r"\Z")

    def matches(name: str) -> bool:
        hit = rx.match(name)
        return bool(hit) and pattern.name % int(hit.group(1)) == name

    return matches


def _describe(p: Path) -> str:
    if p.is_symlink():
        return f"a symlink to {os.readlink(p)!r}"
    kind = output_kind(p)
    if kind:
        name = KINDS.get(kind, f"a relume {kind}")
        foreign = foreign_entry(p) if p.is_dir() else None
        return name if foreign is None else f"{name} holding {foreign!r}, which relume did not write"
    if p.is_dir():
        try:
            names = sorted(os.listdir(p))
        except OSError as exc:
            return f"a folder relume cannot read ({exc.strerror})"
        shown = ", ".join(repr(n) for n in names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
        return f"a folder holding {shown}" if names else "an empty folder"
    return "a file relume did not write"


def _replaceable(p: Path, kind: str) -> bool:
    if not os.path.lexists(p):
        return True
    if p.is_dir() and not p.is_symlink():
        with contextlib.suppress(OSError):
            if not os.listdir(p):
                return True
        return is_output(p, kind) and foreign_entry(p) is None
    return is_output(p, kind)


def check_output(path, kind: str, *, inputs=(), force: bool = False, what: str = "output",
                 make_parents: bool = False) -> Path:
    """Check an output location before any work, and claim it for this process.

    Parameters
    ----------
    path : str or PathLike
        Exactly where the command will write (for ``kind="frames"``, the printf pattern).
    kind : str
        One of :data:`KINDS`.
    inputs : iterable of path or (label, path), keyword-only
        What the command reads: the output may not be any of them, nor a folder holding one, nor
        inside an input Zarr store. Their leftovers of killed writers are recovered (:func:`recover`).
    force : bool, keyword-only
        Replace an existing path that is not a relume output of ``kind``. Never allows ``.``, ``/``,
        the home folder, a parent of the working folder or an input.
    what : str, keyword-only
        The option's name in messages.
    make_parents : bool, keyword-only
        Create missing parent folders (``--report new/dir``) instead of refusing them.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        One line naming the option, the rule and the path.
    """
    require(kind in KINDS, f"output kind must be one of {sorted(KINDS)}, got {kind!r}")
    p = Path(path)
    require(str(path) != "", f"{what} must name a file or folder, got an empty path")
    why = _protected(p)
    require(why is None, f"{what} {str(path)!r} must not be {why}, even with --force")
    if p.name in ("", ".", ".."):
        p = _resolved(p)
    parent = _parent(p)
    if make_parents and not parent.exists():
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{what} folder {str(parent)!r} must exist or be creatable, could not create it ({exc.strerror})") from None
    require(parent.is_dir(), f"{what} folder {str(parent)!r} must exist, no such folder")
    why = _conflict(p, inputs, frames=kind == "frames")
    require(why is None, f"{what} {str(path)!r} must not be an input of this command, it is {why}")
    for item in inputs:
        value = item[1] if isinstance(item, tuple) else item
        if value is not None and str(value) != "":
            recover(value)
    had = _key(p) in _LOCKS
    _claim(p, what, force)
    try:
        _recover_locked(p, _stale_leftovers(p))
        if kind == "frames":
            _check_frames(p, force, what)
        else:
            _check_replaceable(p, kind, force, what)
    except BaseException:
        if not had:
            release(p)
        raise
    return p


#: Kinds that are always folders.
_FOLDER_KINDS = ("model", "partial", "report", "session", "viewer")


def _check_replaceable(p: Path, kind: str, force: bool, what: str) -> None:
    if not force and not _replaceable(p, kind):
        rule = f"absent or {KINDS[kind]}"
        if kind in _FOLDER_KINDS and not p.is_dir():
            rule = f"a folder: absent, empty or {KINDS[kind]}"
        raise InputError(f"{what} {str(p)!r} must be {rule}, got {_describe(p)}; "
                         f"choose another path or pass --force to replace it")


# ---- publishing ---------------------------------------------------------------------------------

@contextlib.contextmanager
def _deferred_interrupts():
    """Hold SIGINT and SIGTERM while a commit runs (main thread only), then deliver them."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(ValueError, OSError):
            old[sig] = signal.signal(sig, lambda s, f: got.append(s))
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        for sig in got:
            handler = old.get(sig)
            if callable(handler):
                handler(sig, None)
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), sig)


def commit(src, path, kind: str) -> None:
    """Mark ``src`` (a finished file or folder beside ``path``), fsync it and replace ``path`` with it
    (module docstring, "Replacing"). The caller holds the path's lock."""
    src, p = Path(src), Path(path)
    mark(src, kind)
    _fsync_tree(src)
    parent = _parent(p)
    with _deferred_interrupts():
        if not src.is_dir() and not (p.is_dir() and not p.is_symlink()):
            os.replace(src, p)
            fsync_dir(parent)
            return
        aside = None
        if os.path.lexists(p):
            aside = _aside_name(p)
            if os.path.lexists(aside):
                _remove(aside)
            os.rename(p, aside)
        try:
            os.rename(src, p)
        except BaseException:
            if aside is not None and not os.path.lexists(p):
                os.rename(aside, p)
            raise
        fsync_dir(parent)
        if aside is not None:
            _remove(aside)


_DISK_ERRORS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO, errno.EFBIG)


def is_disk_error(exc: BaseException) -> bool:
    """Whether ``exc`` is the disk refusing a write (full, over quota, read-only, no permission, I/O)."""
    return isinstance(exc, OSError) and exc.errno in _DISK_ERRORS


@contextlib.contextmanager
def _temporary_of(target: Path, tmp: Path, what: str):
    """Around a publication into ``tmp``: on any failure ``tmp`` is removed (a refused write is one
    :class:`InputError` naming ``target``); however it ends, ``target``'s claim is given back."""
    try:
        yield
    except OSError as exc:
        _remove(tmp)
        if is_disk_error(exc):
            raise InputError(f"{what} {str(target)!r} must be writable, the write failed ({exc.strerror})") from None
        raise
    except BaseException:
        _remove(tmp)
        raise
    finally:
        release(target)


@contextlib.contextmanager
def publish(path, kind: str, *, force: bool = False, suffix: str | None = None, what: str = "output"):
    """Write an output through a temporary path and replace ``path`` with it on success.

    Parameters
    ----------
    path : str or PathLike
    kind : str
        One of :data:`KINDS` (not ``frames``: see :func:`publish_frames`).
    force : bool, keyword-only
        As for :func:`check_output` (done here again, for callers of the library).
    suffix : str, keyword-only, optional
        The temporary's suffix (default: the target's, so writers that read it pick the format).

    Yields
    ------
    Path
        Not yet existing; make a file or a folder there.

    Raises
    ------
    InputError
        From :func:`check_output`; or when the disk refuses the write (full, read-only, ...).
    """
    p = Path(path)
    if _key(p) in _LOCKS:  # checked by the command (check_output): check again, with its --force
        _check_replaceable(p, kind, force or _LOCKS[_key(p)][3], what)
    else:
        check_output(p, kind, force=force, what=what)
    tmp = _tmp_name(p, p.suffix if suffix is None else suffix)
    with _temporary_of(p, tmp, what):
        yield tmp
        commit(tmp, p, kind)


def discard(path) -> None:
    """Delete an output relume wrote (a finished partial store), crash-safely: renamed to a
    temporary name first (gone from its path at once), then removed; a kill while removing leaves
    only a temporary, which :func:`recover` deletes. The caller holds the path's lock."""
    p = Path(path)
    if not os.path.lexists(p):
        return
    tmp = _tmp_name(p)
    os.rename(p, tmp)
    fsync_dir(_parent(p))
    _remove(tmp)


# ---- numbered sequences -------------------------------------------------------------------------

#: A printf frame-number field: ``%d``, ``%4d``, ``%04d``.
FRAME_FIELD = re.compile(r"%0?\d*d")


def is_frame_pattern(name: str) -> bool:
    """Whether a file name holds a frame-number field (``%04d``)."""
    return bool(FRAME_FIELD.search(Path(str(name)).name))


def frame_files(pattern) -> list[Path]:
    """The existing files of a numbered sequence: every ``NAME`` in the pattern's folder with
    ``NAME == pattern % k`` for an integer ``k >= 0`` (so ``f_%04d.png`` owns ``f_0007.png`` and
    ``f_12345.png``, not ``f_7.png`` nor ``f_0007.png.bak``)."""
    p = Path(pattern)
    matches = _frame_matcher(p)
    out = []
    with contextlib.suppress(OSError):
        for name in os.listdir(_parent(p)):
            if matches(name):
                out.append(_parent(p) / name)
    return sorted(out)


def _check_frames(p: Path, force: bool, what: str) -> None:
    if force:
        return
    for f in frame_files(p):
        if not _replaceable(f, "image"):
            raise InputError(f"{what} {str(p)!r} must name a sequence whose existing frames relume wrote, "
                             f"got {str(f)!r}: {_describe(f)}; choose another pattern or pass --force to replace them")


def _roll_frames_forward(p: Path, new: Path, aside: Path | None, old: Path) -> None:
    """Finish a sequence commit: every old frame into ``old``, every new frame in, ``old`` deleted."""
    parent = _parent(p)
    if aside is not None or not old.exists():
        moving = aside if aside is not None else _aside_name(p, "aside")
        moving.mkdir(exist_ok=True)
        for f in frame_files(p):
            os.replace(f, moving / f.name)
        fsync_dir(moving)
        os.rename(moving, old)
    for f in sorted(new.iterdir()):
        os.replace(f, parent / f.name)
    fsync_dir(parent)
    os.rmdir(new)
    _remove(old)


@contextlib.contextmanager
def publish_frames(pattern, *, force: bool = False, what: str = "output"):
    """Write a numbered sequence into a temporary folder, then replace the old sequence with it.

    The rule: the *old sequence* is every existing file named by the pattern (:func:`frame_files`).
    On success all of them are replaced by the new frames (old frames beyond the new count are
    removed); on any exception, Ctrl-C included, none is touched. The commit: the finished folder
    is renamed ``.PATTERN.relume-new.<pid>`` (complete), the old frames moved into
    ``.PATTERN.relume-aside.<pid>``, renamed ``.PATTERN.relume-old.<pid>`` (all moved), the new
    frames moved in, the folder fsynced, the old deleted. A writer killed during the commit leaves
    a mix until :func:`recover` (run by the next check or write of the pattern) rolls it forward to
    the complete new set.

    Yields
    ------
    Path
        An empty temporary folder; write frames there under their final names (``pattern % k``).
    """
    p = Path(pattern)
    require(is_frame_pattern(p.name), f"{what} {str(p)!r} must hold a frame number field such as %04d")
    if _key(p) in _LOCKS:
        _check_frames(p, force or _LOCKS[_key(p)][3], what)
    else:
        check_output(p, "frames", force=force, what=what)
    tmp = _tmp_name(p)
    with _temporary_of(p, tmp, what):
        tmp.mkdir()
        yield tmp
        for f in tmp.iterdir():
            mark(f, "image")
            _fsync_tree(f)
        fsync_dir(tmp)
        with _deferred_interrupts():
            new = _aside_name(p, "new")
            os.rename(tmp, new)
            fsync_dir(_parent(p))
            _roll_frames_forward(p, new, None, _aside_name(p, "old"))
