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

What counts as "a relume output of kind K"
------------------------------------------
Only what carries relume's marker in its content, never its name (:func:`output_kind`):

==========  =====================================================  ===========================================
kind        marker                                                 also accepted (written before the marker)
==========  =====================================================  ===========================================
model       Zarr root attribute ``relume_output: "model"``         attribute ``format: "relume-model"``
dataset     Zarr root attribute ``relume_output: "dataset"``;      Zarr: a ``relume_render`` attribute;
            ``.npz`` member ``relume_output`` = ``"dataset"``      npz: a ``description`` JSON with ``render``
partial     Zarr root attribute ``relume_output: "partial"``       a ``relume_render`` attribute; a dataset
checkpoint  ``.npz`` member ``relume_output`` = ``"checkpoint"``   ``meta`` JSON of format relume-acquire-checkpoint
image       PNG ``tEXt`` chunk ``relume_output`` = ``image``;
            EXR header string attribute ``relume_output``
video       MP4 metadata ``comment=relume_output=video`` (moov)
report      a file ``.relume-output`` holding ``report``           a folder holding only report.html,
                                                                   results.json and fig*.png
session     a file ``.relume-output`` holding ``session``          ``session.json`` of format relume-capture-session
viewer      a file ``.relume-output`` holding ``viewer``
==========  =====================================================  ===========================================

A numbered sequence's old frames (``frames``) are relume's when every one of them is an ``image``.
An empty folder holds nothing to lose and may be replaced by any kind. Anything else (a photo
named ``my_photo.png``, a folder with a thesis in it, an EXR from another program, a symlink) is
refused unless ``force``.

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
import io
import json
import os
import re
import secrets
import shutil
import signal
import struct
import threading
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..errors import InputError, require

#: The marker's key: a Zarr root attribute, an npz member, a PNG text keyword, an EXR attribute.
MARKER = "relume_output"
#: The marker file of a folder output that is not a Zarr store (report, session).
FOLDER_MARKER = ".relume-output"

#: Every kind of output, as named in messages.
KINDS = {
    "model": "a relume model store",
    "dataset": "a relume dataset",
    "partial": "a relume partial render store",
    "checkpoint": "a relume acquire checkpoint",
    "image": "an image written by relume",
    "video": "a video written by relume",
    "frames": "frames written by relume",
    "report": "a relume report folder",
    "session": "a relume capture session",
    "viewer": "a relume web viewer folder",
}
#: Kinds that may also be replaced by another kind: a partial render store may have been marked a
#: dataset just before it was renamed to its output.
_ALSO = {"partial": ("dataset",)}

#: Files of a report folder written before the marker existed.
_REPORT_FILES = re.compile(r"^(report\.html|results\.json|fig[\w-]*\.png)$")
#: Bytes of a file's head read to find a marker (PNG text chunks and EXR headers come first).
_HEAD_BYTES = 1 << 20
#: Largest zarr.json / moov box read to find a marker (attributes hold the capture history).
_META_BYTES = 64 << 20

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
EXR_MAGIC = b"\x76\x2f\x31\x01"
ZIP_MAGIC = b"PK\x03\x04"
VIDEO_MARKER = f"{MARKER}=video"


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


# ---- markers ----------------------------------------------------------------------------------

def _read_head(p: Path, n: int = _HEAD_BYTES) -> bytes:
    with open(p, "rb") as fh:
        return fh.read(n)


def _png_text(head: bytes) -> dict[str, str]:
    """tEXt chunks before the first IDAT of a PNG's head."""
    out, i = {}, 8
    while i + 8 <= len(head):
        length, ctype = struct.unpack(">I4s", head[i:i + 8])
        if ctype in (b"IDAT", b"IEND"):
            break
        if ctype == b"tEXt":
            key, _, value = head[i + 8:i + 8 + length].partition(b"\0")
            out[key.decode("latin-1")] = value.decode("latin-1")
        i += 12 + length
    return out


def png_with_marker(data: bytes, kind: str = "image") -> bytes:
    """PNG bytes with a ``tEXt`` chunk ``relume_output = kind`` right after IHDR."""
    require(data[:8] == PNG_MAGIC and data[12:16] == b"IHDR", "png_with_marker needs PNG bytes starting with IHDR")
    end = 8 + 12 + struct.unpack(">I", data[8:12])[0]
    body = b"tEXt" + MARKER.encode() + b"\0" + kind.encode()
    chunk = struct.pack(">I", len(body) - 4) + body + struct.pack(">I", zlib.crc32(body) & 0xFFFFFFFF)
    return data[:end] + chunk + data[end:]


def _exr_attributes(head: bytes) -> dict[str, bytes]:
    """Header attributes ``name -> raw value`` of an OpenEXR file's head."""
    out, i = {}, 8
    while i < len(head):
        j = head.find(b"\0", i)
        if j < 0 or j == i:
            break
        name = head[i:j].decode("latin-1")
        k = head.find(b"\0", j + 1)
        if k < 0 or k + 5 > len(head):
            break
        (size,) = struct.unpack("<i", head[k + 1:k + 5])
        out[name] = head[k + 5:k + 5 + size]
        i = k + 5 + size
    return out


def _mp4_has_marker(p: Path) -> bool:
    """Whether the ``moov`` box of an MP4 names :data:`VIDEO_MARKER` (top-level boxes walked)."""
    size_all = p.stat().st_size
    with open(p, "rb") as fh:
        pos = 0
        while pos + 8 <= size_all:
            fh.seek(pos)
            size, btype = struct.unpack(">I4s", fh.read(8))
            header = 8
            if size == 1:
                size, header = struct.unpack(">Q", fh.read(8))[0], 16
            elif size == 0:
                size = size_all - pos
            if size < header:
                return False
            if btype == b"moov":
                return VIDEO_MARKER.encode() in fh.read(min(size - header, _META_BYTES))
            pos += size
    return False


def _npz_kind(p: Path) -> str | None:
    try:
        with np.load(p, allow_pickle=False) as z:
            if MARKER in z.files:
                return str(z[MARKER])
            if "meta" in z.files and json.loads(str(z["meta"])).get("format") == "relume-acquire-checkpoint":
                return "checkpoint"
            if "description" in z.files and "T" in z.files:
                desc = json.loads(str(z["description"]) or "null")
                if isinstance(desc, dict) and "render" in desc:
                    return "dataset"
    except Exception:  # not an npz, damaged, pickled, foreign JSON: not relume's
        return None
    return None


def _zarr_attributes(p: Path) -> dict | None:
    meta = p / "zarr.json"
    try:
        if not meta.is_file() or meta.stat().st_size > _META_BYTES:
            return None
        attrs = json.loads(meta.read_text()).get("attributes", {})
    except (OSError, ValueError, AttributeError):
        return None
    return attrs if isinstance(attrs, dict) else None


def _folder_kind(p: Path) -> str | None:
    attrs = _zarr_attributes(p)
    if attrs is not None:
        if isinstance(attrs.get(MARKER), str):
            return attrs[MARKER]
        if attrs.get("format") == "relume-model":
            return "model"
        if attrs.get("relume_render"):
            return "partial" if (p / "done").is_dir() and not (p / "light_positions").is_dir() else "dataset"
        return None
    marker = p / FOLDER_MARKER
    with contextlib.suppress(OSError, UnicodeDecodeError):
        if marker.is_file():  # the kind, then what relume wrote (:func:`foreign_entry`)
            lines = marker.read_text().splitlines()
            return (lines[0].strip() if lines else "") or None
    with contextlib.suppress(OSError, ValueError, AttributeError):
        if json.loads((p / "session.json").read_text()).get("format") == "relume-capture-session":
            return "session"
    with contextlib.suppress(OSError):
        names = os.listdir(p)
        if names and "report.html" in names and all(_REPORT_FILES.match(n) for n in names):
            return "report"
    return None


def _tree_files(p: Path) -> list[str]:
    """Every file and symlink under folder ``p``, as sorted POSIX paths relative to it (the marker excluded)."""
    out = []
    for root, dirs, files in os.walk(p):
        base = Path(root).relative_to(p)
        out += [(base / n).as_posix() for n in files + [d for d in dirs if os.path.islink(os.path.join(root, d))]]
    return sorted(f for f in out if f != FOLDER_MARKER)


def foreign_entry(path) -> str | None:
    """The first entry of a relume folder output that relume did not write, or None.

    A report, viewer or session folder lists what relume wrote in its marker file (one relative path
    a line after the kind); anything else inside is foreign, a user's notes or photos as much as a
    capture session's ingested batches. A Zarr store holds only Zarr nodes: ``zarr.json`` in every
    folder, sub-nodes in groups, numbered chunks under an array's ``c/``. A folder that is not a relume
    output has no foreign entry by this definition (it is refused as a whole).
    """
    p = Path(path)
    if (p / "zarr.json").is_file():
        return _zarr_foreign(p)
    try:
        listed = set((p / FOLDER_MARKER).read_text().splitlines()[1:])
    except (OSError, UnicodeDecodeError):  # no marker: a report by its names; nothing else is relume's alone
        listed = set()
    for f in _tree_files(p):
        if f not in listed and not (not listed and _REPORT_FILES.match(f)):
            return f
    return None


_CHUNK_NAME = re.compile(r"^\d+$")


def _zarr_foreign(root: Path) -> str | None:
    """The first path under a Zarr store that is not part of a Zarr node (:func:`foreign_entry`)."""
    stack = [root]
    while stack:
        d = stack.pop()
        try:
            node = json.loads((d / "zarr.json").read_text()).get("node_type")
            entries = sorted(os.scandir(d), key=lambda e: e.name)
        except (OSError, ValueError, AttributeError):
            return (d / "zarr.json").relative_to(root).as_posix()
        for e in entries:
            rel = Path(e.path).relative_to(root).as_posix()
            if e.name == "zarr.json" and e.is_file(follow_symlinks=False):
                continue
            if e.is_symlink():
                return rel
            if node == "array" and e.name == "c" and e.is_dir():
                bad = _chunks_foreign(Path(e.path))
                if bad is not None:
                    return Path(bad).relative_to(root).as_posix()
            elif node == "group" and e.is_dir() and (Path(e.path) / "zarr.json").is_file():
                stack.append(Path(e.path))
            else:
                return rel
    return None


def _chunks_foreign(c: Path) -> str | None:
    """The first entry under an array's chunk folder that is not a numbered chunk or chunk folder."""
    for root, dirs, files in os.walk(c):
        for n in sorted(dirs + files):
            if not _CHUNK_NAME.match(n) or os.path.islink(os.path.join(root, n)):
                return os.path.join(root, n)
    return None


def output_kind(path) -> str | None:
    """The kind of relume output at ``path`` (module docstring), or None (absent, foreign, damaged).

    Reads at most the file's head (1 MiB), a Zarr store's ``zarr.json`` or an MP4's ``moov`` box.
    """
    p = Path(path)
    try:
        if p.is_symlink() or not p.exists():
            return None
        if p.is_dir():
            return _folder_kind(p)
        head = _read_head(p)
    except OSError:
        return None
    try:
        if head.startswith(PNG_MAGIC):
            return _png_text(head).get(MARKER)
        if head.startswith(EXR_MAGIC):
            value = _exr_attributes(head).get(MARKER)
            return value.decode("latin-1") if value else None
        if head.startswith(ZIP_MAGIC):
            return _npz_kind(p)
        if head[4:8] == b"ftyp":
            return "video" if _mp4_has_marker(p) else None
    except (struct.error, OSError, UnicodeDecodeError):
        return None
    return None


def is_output(path, kind: str) -> bool:
    """Whether ``path`` holds a relume output of ``kind`` (or one ``kind`` may replace)."""
    found = output_kind(path)
    return found == kind or found in _ALSO.get(kind, ())


def mark(path, kind: str) -> None:
    """Put relume's marker on a finished (unpublished) output: Zarr attribute, npz member, PNG
    chunk or marker file; EXR and MP4 writers add theirs while writing (checked here).

    Raises
    ------
    RuntimeError
        If the format cannot be marked here and its writer did not mark it (a bug, not a user error).
    """
    p = Path(path)
    if p.is_dir():
        if (p / "zarr.json").is_file():
            meta = json.loads((p / "zarr.json").read_text())
            if meta.get("attributes", {}).get(MARKER) != kind:
                meta.setdefault("attributes", {})[MARKER] = kind
                atomic_write_bytes(p / "zarr.json", json.dumps(meta, indent=2).encode())
        else:
            (p / FOLDER_MARKER).write_text(kind + "\n" + "".join(f + "\n" for f in _tree_files(p)))
        return
    head = _read_head(p, 64)
    if head.startswith(PNG_MAGIC) and _png_text(_read_head(p)).get(MARKER) != kind:
        p.write_bytes(png_with_marker(p.read_bytes(), kind))
    elif head.startswith(ZIP_MAGIC) and _npz_kind(p) != kind:
        buf = io.BytesIO()
        np.lib.format.write_array(buf, np.asarray(kind), allow_pickle=False)
        with zipfile.ZipFile(p, "a") as z:
            z.writestr(MARKER + ".npy", buf.getvalue())
    if output_kind(p) != kind:
        raise RuntimeError(f"relume bug: the {kind} written at {str(p)!r} carries no relume_output marker")


def marker_array(kind: str) -> np.ndarray:
    """The npz member that marks an ``.npz`` output: ``relume_output = np.asarray(kind)``."""
    return np.asarray(kind)


# ---- locks ------------------------------------------------------------------------------------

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


@contextlib.contextmanager
def _temporary_of(target: Path, tmp: Path, what: str):
    """Around a publication into ``tmp``: on any failure ``tmp`` is removed (a refused write is one
    :class:`InputError` naming ``target``); however it ends, ``target``'s claim is given back."""
    try:
        yield
    except OSError as exc:
        _remove(tmp)
        if exc.errno in _DISK_ERRORS:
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
