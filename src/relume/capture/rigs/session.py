"""Capture sessions for a physical rig (the paper's section 4 device), operated by a person or a script.

A session is a folder that the adaptive loop of Figure 3 fills batch by batch::

    relume capture init DIR --image WxH --lights LXxLY [--calibration FILE]
    relume capture plan DIR        # the next step: lights to show (with projector patterns),
                                   # or, once their columns are in, the pixels to aim the lasers at
    relume capture ingest DIR BATCH   # read what was captured for that step
    relume capture status DIR      # where the loop stands against ε
    relume capture finish DIR -o MODEL

Layout of ``DIR``::

    session.json                       settings (written once, at init)
    calibration.npz                    light gains on a coarse grid, dual-camera correspondence,
                                       camera response curves (optional)
    capture/batch-0001-columns/        what ``plan`` asks for: batch.json (the lights, their
        batch.json, patterns/          projector coordinates) and a pattern image per light;
                                       the operator puts the captured images here
    data/batch-0001-columns.npz        ingested, calibrated columns of batch 1 (one atomic file)
    data/batch-0001-rows.npz           ingested rows of batch 1 and the loop's iteration record

**Durability.** Each ingest validates every image first, then writes exactly one data file by
temporary file, fsync and rename (and fsyncs the folder). The session's state is *which data files
exist*, so a killed ingest leaves the session as it was (a stray ``.tmp`` file is ignored and
removed by the next ingest), and ingesting a batch that is already in changes nothing.

**Columns** (images of the scene under one light) arrive as HDR EXR files or as exposure brackets
(8-bit PNGs with their exposure times) merged with OpenCV's Debevec calibration and merge. Camera
images larger than the model's image are area-averaged down. Each column is divided by its
light's colour and intensity, interpolated bilinearly from the calibration's coarse grid (the
paper: a 40 x 40 grid). **Rows** arrive as dual-camera images of the diffuser; each light's value
is read at its position in the dual image through the calibration's homography (or
correspondence table), averaged over the light's footprint. Rows are then brought to the columns'
scale by least squares per channel on their overlap ``A`` (the paper scales one side to the other;
we scale the rows, so that the columns keep the calibrated unit-power units of the dataset contract).

This module holds the session's state (its folder, settings and ingested batches: :class:`Session`,
:func:`init_session`, :func:`status`); the other jobs are beside it: calibration
(:mod:`~relume.capture.rigs.calibration`), HDR images (:mod:`~relume.capture.rigs.hdr`), the steps
plan / ingest / finish (:mod:`~relume.capture.rigs.session_steps`) and the session as a rig
(:mod:`~relume.capture.rigs.session_rig`).

References
----------
Wang et al. 2009, section 4 ("Device Setup and Calibration", "Column Sampling", "Row Sampling");
Debevec and Malik 1997 (HDR from exposure brackets).
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import InputError, require
from ...io.checks import check_indices, check_int_list, is_int, is_number, read_json_file, read_npz_member
from ...io.atomic import recover_before_read
from ...io.claims import releasing_claims
from ...io.durable import atomic_write_json
from ...core.samples import Samples
from ..paper_loop import sample_limits, stop_reason
from ..sample_sets import aligned
from .calibration import Calibration, load_calibration, save_calibration


SESSION_FORMAT = "relume-capture-session"

SESSION_VERSION = 1

#: The paper's projector resolution (section 4: dual images "downsampled to 1024x768 to match
#: the projector's resolution"), the default for pattern images.
DEFAULT_PROJECTOR = (1024, 768)

BATCH_FILE = "batch.json"


@dataclass(frozen=True)
class Step:
    """Where a session stands: the next thing to capture, or done."""

    batch: int
    kind: str  # "columns", "rows", "patterns", "light-patterns", "pixel-patterns", "check" or "done"
    reason: str = ""


def check_session_config(cfg, where: str) -> dict:
    """Check a session.json's settings (what :func:`init_session` writes); return them.

    Raises
    ------
    InputError
        Naming the file, the setting, the rule and the value.
    """
    require(isinstance(cfg, dict), f"session file {where!r} must be a JSON object, got {type(cfg).__name__}")
    require(cfg.get("format") == SESSION_FORMAT and is_int(cfg.get("version")) and cfg.get("version") == SESSION_VERSION,
            f"session file {where!r} must be {SESSION_FORMAT!r} version {SESSION_VERSION}, got {cfg.get('format')!r} {cfg.get('version')!r}")
    check_int_list(cfg.get("image"), f"session file {where!r}: image", lengths=(2,))
    check_int_list(cfg.get("lights"), f"session file {where!r}: lights", lengths=(2,))
    check_int_list(cfg.get("projector", list(DEFAULT_PROJECTOR)), f"session file {where!r}: projector", lengths=(2,))
    for key in ("channels", "batch"):
        require(is_int(cfg.get(key)) and cfg[key] >= 1, f"session file {where!r}: {key} must be an integer >= 1, got {cfg.get(key)!r}")
    require(is_number(cfg.get("eps")) and cfg["eps"] > 0, f"session file {where!r}: eps must be a finite number > 0, got {cfg.get('eps')!r}")
    require(is_int(cfg.get("seed")) and 0 <= cfg["seed"] < 2**32, f"session file {where!r}: seed must be an integer in [0, 2^32), got {cfg.get('seed')!r}")
    m = cfg.get("max_samples")
    require(m is None or (is_int(m) and m >= 1), f"session file {where!r}: max_samples must be null or an integer >= 1, got {m!r}")
    p = cfg.get("patterns")
    if p is not None:  # a session under light patterns (relume.capture.rigs.session_patterns)
        from .session_patterns import check_session_patterns

        require(isinstance(p, dict), f"session file {where!r}: patterns must be null or an object, got {type(p).__name__}")
        W, H = cfg["image"]
        Lx, Ly = cfg["lights"]
        try:
            check_session_patterns(p.get("method"), p.get("images"), (int(Ly), int(Lx)))
        except InputError as exc:
            raise InputError(f"session file {where!r}: {exc}") from None
    return cfg


class Session:
    """A capture session folder (see the module notes). Cheap to open; every method reads the files."""

    def __init__(self, path):
        self.path = Path(path)
        recover_before_read(self.path)
        cfg_path = self.path / "session.json"
        require(cfg_path.is_file(), f"session {str(path)!r} must be a capture session folder (no session.json; run relume capture init)")
        cfg = check_session_config(read_json_file(cfg_path, f"session file {str(cfg_path)!r}"), str(cfg_path))
        self.config = cfg
        W, H = cfg["image"]
        self.image_shape = (int(H), int(W), int(cfg["channels"]))
        Lx, Ly = cfg["lights"]
        self.light_shape = (int(Ly), int(Lx))
        self.batch = int(cfg["batch"])
        self.eps = float(cfg["eps"])
        self.seed = int(cfg["seed"])
        self.max_samples = cfg.get("max_samples")
        self._patterns = cfg.get("patterns")
        self._calibration = None
        self._check = None

    @property
    def patterns(self) -> dict | None:
        """``{"method", "images"}`` for a session under light patterns (:mod:`.session_patterns`), else
        None. An auto session (``--patterns auto``) is ``{"method": "auto", ...}`` until its check is
        in, then what the check made it (:func:`~relume.capture.rigs.session_patterns.resolved_patterns`:
        optical Arnoldi or Hadamard on the images left, or None for the loop's columns and rows)."""
        from .session_patterns import AUTO, resolved_patterns

        p = self._patterns
        if p is None or p["method"] != AUTO:
            return p
        check = self.multiplexing()
        if check is None:
            return p
        dual = tuple(self.calibration().dual_size) != (0, 0)
        return resolved_patterns(int(p["images"]), check, dual=dual, light_shape=self.light_shape)

    @property
    def auto(self) -> bool:
        """Whether the session was made with ``--patterns auto`` (relume's default: the check decides)."""
        return self._patterns is not None and self._patterns["method"] == "auto"

    def check_pending(self) -> bool:
        """Whether an auto session still has to capture its multiplexing check."""
        return self.auto and self.multiplexing() is None

    def check_plan(self):
        """An auto session's check step (:func:`~relume.capture.rigs.session_patterns.check_plan`): the
        two lights the loop's first batch starts with (:func:`relume.capture.paper_loop.next_batch_lights`)."""
        from ..paper_loop import next_batch_lights
        from .session_patterns import check_plan

        lights = next_batch_lights(self.light_shape, None, 2, seed=self.seed)
        return check_plan(self.light_shape, lights, seed=self.seed)

    def multiplexing(self):
        """An auto session's check (:class:`relume.core.multiplexing.MultiplexingCheck`) from its
        ingested images, or None before they are in (or in a session that is not auto)."""
        from .session_patterns import CHECK_KIND, session_check

        if self._check is None and self.auto:
            M = self._step_images(0, CHECK_KIND, self.check_plan(), "multiplexing check")
            if M is not None:  # data files are never rewritten: the verdict is kept
                self._check = session_check(M, int(np.prod(self.light_shape)))
        return self._check

    # -- files
    @property
    def data_dir(self) -> Path:
        return self.path / "data"

    def data_file(self, batch: int, kind: str) -> Path:
        return self.data_dir / f"batch-{batch:04d}-{kind}.npz"

    def capture_dir(self, batch: int, kind: str) -> Path:
        return self.path / "capture" / f"batch-{batch:04d}-{kind}"

    def calibration(self) -> Calibration:
        if self._calibration is None:
            p = self.path / "calibration.npz"
            if p.is_file():
                self._calibration = load_calibration(p, channels=self.image_shape[2])
            else:  # uncalibrated rig: unit gains, no dual correspondence
                self._calibration = Calibration(np.ones((2, 2, self.image_shape[2]), np.float32))
        return self._calibration

    def response(self, which: str) -> np.ndarray | None:
        """A camera's response: the calibration's, else one calibrated from an earlier batch."""
        cal = self.calibration()
        stored = cal.response if which == "prime" else cal.dual_response
        if stored is not None:
            return stored
        p = self.data_dir / f"response-{which}.npy"
        if not p.is_file():
            return None
        try:
            r = np.load(p, allow_pickle=False)
        except Exception as exc:  # ValueError, OSError, EOFError: truncated or foreign
            raise InputError(f"session data {str(p)!r} is damaged, could not read it ({exc})") from None
        require(r.ndim == 3 and r.shape[:2] == (256, 1) and r.dtype.kind == "f" and bool(np.all(np.isfinite(r))) and r.min() > 0,
                f"session data {str(p)!r} must be a positive (256, 1, C) response curve, got shape {r.shape}")
        return r

    # -- state: which data files exist
    def batches(self) -> list[dict]:
        """Ingested batches in order: ``{"batch", "lights", "columns", "pixels", "rows", "iteration"}``."""
        out = []
        k = 1
        H, W, C = self.image_shape
        n = int(np.prod(self.light_shape))
        while self.data_file(k, "columns").is_file():
            entry = {"batch": k}
            f = self.data_file(k, "columns")
            entry.update(_read_npz(f, ("lights", "columns")))
            _check_data(f, entry["lights"], entry["columns"], n, (H * W * C, None))
            rows_file = self.data_file(k, "rows")
            if rows_file.is_file():
                r = _read_npz(rows_file, ("pixels", "rows", "iteration"))
                _check_data(rows_file, r["pixels"], r["rows"], H * W, (None, n), per_index=C)
                entry.update(pixels=r["pixels"], rows=r["rows"], iteration=_check_iteration(r["iteration"], rows_file))
            out.append(entry)
            if "rows" not in entry:
                break
            k += 1
        for key, size in (("lights", n), ("pixels", H * W)):
            parts = [b[key] for b in out if key in b]
            if parts:
                check_indices(np.concatenate(parts), size, f"session {str(self.path)!r}: {key} of all batches")
        return out

    # -- a session under light patterns (relume.capture.rigs.session_patterns)
    def pattern_plan(self):
        """The patterns of a pattern session (:func:`~relume.capture.rigs.session_patterns.planned_patterns`
        with its settings and seed)."""
        from .session_patterns import planned_patterns

        require(self.patterns is not None, f"session {str(self.path)!r} is not a session under light patterns")
        if self.check_pending():
            return self.check_plan()
        return planned_patterns(self.patterns["method"], self.light_shape, self.patterns["images"], seed=self.seed)

    def pattern_images(self) -> np.ndarray | None:
        """The ingested images of a pattern session, ``(m, K)`` float32 (column ``k`` under planned
        pattern ``k``, as captured), checked against the plan; None before they are ingested."""
        return self._step_images(1, "patterns", self.pattern_plan(), "planned patterns")

    def _step_images(self, batch: int, kind: str, plan, what: str) -> np.ndarray | None:
        """A planned pattern step's images ``(m, K)`` float32, checked against ``plan``; None before they are in."""
        from ...io.checks import check_values

        f = self.data_file(batch, kind)
        if not f.is_file():
            return None
        d = _read_npz(f, ("images", "keys"))
        keys = plan.keys
        H, W, C = self.image_shape
        where = f"session data {str(f)!r}"
        require(tuple(str(k) for k in np.atleast_1d(d["keys"])) == keys,
                f"{where} must hold the images of this session's {what}, it holds others")
        M = d["images"]
        require(M.dtype.kind == "f" and M.shape == (H * W * C, len(keys)),
                f"{where} must hold images of shape {(H * W * C, len(keys))}, got {M.shape} {M.dtype}")
        check_values(M, where, non_negative=True)
        return np.asarray(M, dtype=np.float32)

    def arnoldi_records(self) -> list:
        """The ingested steps of an Arnoldi session in order
        (:class:`~relume.capture.rigs.session_arnoldi.Record`), each file checked."""
        from .session_arnoldi import LIGHT_PATTERNS, PIXEL_PATTERNS, check_record

        out = []
        while True:
            k = len(out) + 1
            found = [f for f in (self.data_file(k, LIGHT_PATTERNS), self.data_file(k, PIXEL_PATTERNS)) if f.is_file()]
            if not found:
                return out
            require(len(found) == 1, f"session {str(self.path)!r} holds two data files for step {k}; "
                                     f"one of {[f.name for f in found]} is not the session's")
            where = f"session data {str(found[0])!r}"
            out.append(check_record(_read_npz(found[0], ("kind", "patterns", "images")), where,
                                    self.image_shape, self.light_shape))

    def arnoldi_next(self):
        """An Arnoldi session's replay (:func:`~relume.capture.rigs.session_arnoldi.next_arnoldi_step`):
        ``(records, needed or None)``."""
        from .calibration import light_gains
        from .session_arnoldi import next_arnoldi_step

        records = self.arnoldi_records()
        gains = light_gains(self.calibration(), self.light_shape).reshape(-1, self.image_shape[2])
        need, _ = next_arnoldi_step(records, int(self.patterns["images"]), gains, self.image_shape, self.light_shape,
                                    seed=self.seed)
        return records, need

    def history(self) -> list[dict]:
        return [b["iteration"] for b in self.batches() if "iteration" in b]

    def taken(self) -> tuple[np.ndarray, np.ndarray]:
        """Flat indices of the lights and pixels ingested so far."""
        bs = self.batches()
        lights = [b["lights"] for b in bs]
        pixels = [b["pixels"] for b in bs if "pixels" in b]
        empty = np.zeros(0, np.int64)
        return (np.concatenate(lights).astype(np.int64) if lights else empty,
                np.concatenate(pixels).astype(np.int64) if pixels else empty)

    def limits(self) -> tuple[int, int]:
        """The most pixels and lights the loop may sample (:func:`relume.capture.paper_loop.sample_limits`)."""
        return sample_limits(self, self.max_samples, symmetric=False)

    def next_step(self) -> Step:
        """The loop's next step: the rows of a batch whose columns are in, a new batch, or done
        (:func:`relume.capture.paper_loop.stop_reason` on the last iteration, as ``relume acquire``).
        A pattern session has one step, its patterns, then is done; an Arnoldi session one step per
        pattern, found by replaying the iteration on what is in (:meth:`arnoldi_next`)."""
        if self.check_pending():
            return Step(0, "check")
        if self.patterns is not None and self.patterns["method"] == "arnoldi":
            return arnoldi_step(*self.arnoldi_next())
        if self.patterns is not None:
            done = self.data_file(1, "patterns").is_file()
            return Step(1, "done", "patterns ingested") if done else Step(1, "patterns")
        bs = self.batches()
        if bs and "rows" not in bs[-1]:
            return Step(len(bs), "rows")
        if bs:
            last = bs[-1]["iteration"]
            max_rows, max_cols = self.limits()
            reason = stop_reason(last["ratio"], last["rows"], last["cols"], eps=self.eps, max_rows=max_rows, max_cols=max_cols)
            if reason is not None:
                return Step(len(bs), "done", reason)
        return Step(len(bs) + 1, "columns")

    # -- samples
    def measured(self, new_pixels: np.ndarray | None = None, new_rows: np.ndarray | None = None) -> Samples | None:
        """What the session holds as :class:`~relume.core.samples.Samples`, as measured (rows not aligned).

        Parameters
        ----------
        new_pixels : ndarray of shape (r',), optional
        new_rows : ndarray of shape (r'·C, n), optional
            The rows of the last batch, whose columns are in, before they are written: the samples
            then hold every batch. Without them, the complete batches only.

        Returns
        -------
        Samples, or None when no batch is complete (and no rows are given)
        """
        bs = self.batches()
        if new_rows is None:
            bs = [b for b in bs if "rows" in b]
        if not bs:
            return None
        columns = np.concatenate([b["columns"] for b in bs], axis=1).astype(np.float32)
        lights = np.concatenate([b["lights"] for b in bs]).astype(np.int64)
        rows = [b["rows"] for b in bs if "rows" in b] + ([] if new_rows is None else [new_rows])
        pixels = [b["pixels"] for b in bs if "pixels" in b] + ([] if new_pixels is None else [new_pixels])
        return Samples(np.ascontiguousarray(columns), np.ascontiguousarray(np.concatenate(rows, axis=0), dtype=np.float32),
                       np.concatenate(pixels).astype(np.int64), lights, self.image_shape, self.light_shape, False).validate()

    def samples(self) -> Samples | None:
        """The complete batches, rows aligned to the columns (:func:`relume.capture.sample_sets.aligned`).

        Returns
        -------
        Samples, or None when no batch is complete
        """
        s = self.measured()
        return None if s is None else aligned(s)


def _read_npz(path: Path, keys) -> dict:
    where = f"session data {str(path)!r}"
    require(not path.is_file() or zipfile.is_zipfile(path), f"{where} is damaged: not a zip archive (truncated?)")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in keys if k not in z.files]
            require(not missing, f"{where} is damaged: it must hold {list(keys)}, missing {missing}")
            return {k: read_npz_member(z, k, where) for k in keys}
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"{where} is damaged, could not read it ({exc})") from exc


def _check_data(path: Path, index: np.ndarray, values: np.ndarray, size: int, shape: tuple, *, per_index: int = 1) -> None:
    """A session data file's indices (in range, distinct) and values (shape, finite, >= 0)."""
    from ...io.checks import check_values

    where = f"session data {str(path)!r}"
    check_indices(index, size, f"{where}: indices")
    k = index.size * per_index
    want = tuple(k if s is None else s for s in shape) if shape[0] is None else (shape[0], index.size)
    require(values.dtype.kind == "f" and values.shape == want, f"{where} must hold values of shape {want}, got {values.shape} {values.dtype}")
    check_values(values, where, non_negative=True)


def _check_iteration(value: np.ndarray, path: Path) -> dict:
    """The iteration record stored with a rows batch (what :func:`_iteration_record` wrote)."""
    from ...io.checks import parse_json

    where = f"session data {str(path)!r}: iteration"
    require(value.ndim == 0 and value.dtype.kind in "US", f"{where} must be a JSON string")
    record = parse_json(str(value), where, constants=True)
    need = ("iteration", "rows", "cols", "ratio")
    require(isinstance(record, dict) and all(k in record for k in need), f"{where} must be an iteration record with {list(need)}")
    for key in ("iteration", "rows", "cols"):
        require(is_int(record[key]) and record[key] >= 0, f"{where}: {key} must be an integer >= 0, got {record[key]!r}")
    require(isinstance(record["ratio"], (int, float)) and not isinstance(record["ratio"], bool), f"{where}: ratio must be a number, got {record['ratio']!r}")
    return record


@releasing_claims
def init_session(path, *, image: tuple[int, int], lights: tuple[int, int], channels: int = 3,
                 calibration: str | None = None, batch: int = 10, eps: float = 0.05, seed: int = 0,
                 max_samples: int | None = None, projector: tuple[int, int] = DEFAULT_PROJECTOR,
                 patterns: str | None = None, images: int | None = None, force: bool = False) -> Session:
    """Create a session folder (refusing to overwrite a different existing one).

    The folder is made whole in a temporary folder beside it and published in one step
    (:func:`relume.io.atomic.publish`); an existing session with the same settings is returned as it
    is; an existing path that is not an empty folder or a relume session (or a session with other
    settings) is refused unless ``force``.

    Parameters
    ----------
    image : (W, H)
        The model's image size (camera images may be larger: they are area-averaged down).
    lights : (Lx, Ly)
        The light grid on the diffuser.
    calibration : str, optional
        A calibration ``.npz`` (:func:`save_calibration`), copied into the session.
    patterns : {"hadamard", "compressive", "arnoldi", "auto"}, optional
        A session under light patterns (:mod:`relume.capture.rigs.session_patterns`): one step of
        ``images`` patterns instead of the loop's columns and rows; ``arnoldi``: one step per
        pattern, each chosen from the images before it (:mod:`relume.capture.rigs.session_arnoldi`);
        ``auto``: relume's default, the multiplexing check first, then Arnoldi, Hadamard or the
        loop's columns and rows (:attr:`Session.patterns`).
    images : int, optional
        With ``patterns``: every image the session takes.
    """
    p = Path(path)
    require(batch >= 1, f"batch must be >= 1, got {batch}")
    # the loop leaves at least one light and one pixel unsampled (relume.capture.paper_loop.acquire)
    require(int(np.prod(lights)) >= 2, f"lights must be a grid of at least 2 lights (one stays unsampled), "
                                       f"got {'x'.join(str(int(v)) for v in lights)}")
    require(int(np.prod(image)) >= 2, f"image must have at least 2 pixels (one stays unsampled), "
                                      f"got {'x'.join(str(int(v)) for v in image)}")
    require(np.isfinite(eps) and eps > 0, f"eps must be a finite number > 0, got {eps}")
    require(max_samples is None or max_samples >= 1, f"max-samples must be >= 1, got {max_samples}")
    require(is_int(seed) and 0 <= seed < 2**32, f"seed must be an integer in [0, 2^32), got {seed!r}")
    cfg = {"format": SESSION_FORMAT, "version": SESSION_VERSION, "image": list(image), "lights": list(lights),
           "channels": int(channels), "batch": int(batch), "eps": float(eps), "seed": int(seed),
           "max_samples": max_samples, "projector": list(projector)}
    require((patterns is None) == (images is None), f"patterns and images go together, got patterns={patterns!r} images={images!r}")
    if patterns is not None:
        from .session_patterns import check_session_patterns

        method, images = check_session_patterns(patterns, images, (int(lights[1]), int(lights[0])))
        cfg["patterns"] = {"method": method, "images": images}
    from ...io.atomic import check_output, publish
    from ...io.markers import is_output

    if not force and _same_session(p, cfg):  # init is idempotent, also once batches are in
        return Session(p)
    check_output(p, "session", inputs=(("--calibration", calibration),), force=force, what="session",
                 make_parents=True)
    if is_output(p, "session") and (p / "session.json").is_file():
        try:
            Session(p)
        except InputError:
            if not force:
                raise
        require(force, f"session {str(path)!r} already exists with other settings; choose another folder "
                       f"or pass --force to replace it")
    cal = load_calibration(calibration, channels=channels) if calibration else None
    if patterns == "auto":
        require(cal is not None, "patterns auto needs --calibration (the lights' colour and intensity, and the dual "
                                 "camera's setup where the rig has one)")
    if patterns == "arnoldi":
        require(cal is not None and tuple(cal.dual_size) != (0, 0),
                "patterns arnoldi needs the dual setup (pixel patterns imaged by the dual camera): --calibration must "
                "give the dual camera's size and homography or correspondence")
    with publish(p, "session", force=force, what="session") as tmp:
        tmp.mkdir()
        (tmp / "data").mkdir()
        if cal is not None:
            save_calibration(tmp / "calibration.npz", cal)
        atomic_write_json(tmp / "session.json", cfg)
    return Session(p)


def arnoldi_step(records, need) -> Step:
    """An Arnoldi session's next step from its replay (:meth:`Session.arnoldi_next`)."""
    return Step(len(records), "done", "patterns ingested") if need is None else Step(len(records) + 1, need.kind)


def _same_session(p: Path, cfg: dict) -> bool:
    """Whether ``p`` is a readable session made with the settings ``cfg``."""
    from ...io.markers import is_output

    if not (is_output(p, "session") and (p / "session.json").is_file()):
        return False
    try:
        old = Session(p).config
    except InputError:
        return False
    return all(old.get(k) == v for k, v in cfg.items())


def status(session: Session) -> dict:
    """Where the loop stands: the iterations so far, the next step, ε."""
    step = session.next_step()
    lights, pixels = session.taken()
    out = {"session": str(session.path), "eps": session.eps, "iterations": session.history(),
           "rows": int(pixels.size), "cols": int(lights.size), "images": int(pixels.size + lights.size),
           "next": {"batch": step.batch, "kind": step.kind, "stopped": step.reason or None}}
    if step.kind == "check":
        out.update(patterns=dict(session.patterns), images=0)
    elif session.patterns is not None and session.patterns["method"] == "arnoldi":
        out.update(patterns=dict(session.patterns), images=sum(len(r.patterns) for r in session.arnoldi_records()))
    elif session.patterns is not None:
        done = session.data_file(1, "patterns").is_file()
        out.update(patterns=dict(session.patterns), images=int(session.patterns["images"]) if done else 0)
    if session.auto and step.kind != "check":  # the check's images are the session's too
        from .session_patterns import CHECK_IMAGES

        out.update(multiplexing=session.multiplexing().record(), check_images=CHECK_IMAGES,
                   images=out["images"] + CHECK_IMAGES)
    return out
