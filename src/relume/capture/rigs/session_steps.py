"""The steps of a capture session: plan the next batch, ingest what was captured, finish the model.

They drive the loop of Figure 3 exactly as ``relume acquire`` does (:mod:`relume.capture.paper_loop`:
the same light and pixel choice, stopping statistics and stopping rule, with the session's seed,
batch and ε), one step per command of the person or script operating the rig::

    relume capture plan DIR           # write the next step's folder: lights with projector patterns,
                                      # or, once their columns are in, the pixels for the lasers
    relume capture ingest DIR BATCH   # read the captured images of that step (atomic, idempotent)
    relume capture finish DIR -o MODEL

**Columns** are divided by their light's colour and intensity (:mod:`relume.capture.rigs.calibration`);
**rows** are read from the dual camera's image of the diffuser at each light's position, and
brought to the columns' scale by least squares per channel on their overlap ``A``
(:func:`relume.capture.sample_sets.aligned`).
"""

from __future__ import annotations

import io
import json
import os
import time
from pathlib import Path

import numpy as np

from ...errors import InputError, require
from ...io.checks import check_indices, is_int, read_json_file
from ...io.claims import releasing_claims
from ...io.durable import atomic_save_npz, atomic_write_bytes, atomic_write_json
from ..paper_loop import DEFAULT_STOP_GAMMA, iteration_record, next_batch_lights, next_batch_pixels, next_batch_sizes
from .calibration import dual_positions, footprint_radius, light_gains, sample_at
from .hdr import CapturedImage, calibrate_response, check_hdr, find_capture, merge_brackets, read_brackets
from .session import BATCH_FILE, Session, Step, arnoldi_step
from .session_arnoldi import LIGHT_PATTERNS, PIXEL_PATTERNS, SAME_PATTERN, PatternNeeded, Record, record_bytes
from .session_patterns import CHECK_KIND


#: Side of the projected dot in projector pixels (the paper: a 5x5 pixel beam).
DOT_SIDE = 5


def plan(session: Session) -> tuple[Step, Path | None]:
    """Write the capture folder of the next step (idempotent) and return it.

    The steps are those of ``relume acquire``'s loop (:mod:`relume.capture.paper_loop`), with the
    session's seed, batch and ε, the paper's sample choice and stopping kernel. Columns step: the
    batch's lights (:func:`relume.capture.paper_loop.next_batch_lights`: uniformly on the plane), each with
    its plane and projector coordinates and a projector pattern (a white dot on black). Rows step:
    the batch's pixels (:func:`relume.capture.paper_loop.next_batch_pixels`: k-means on all ingested
    columns), each with its ``(x, y)`` for the lasers. A pattern session: its one step of light
    patterns (:mod:`relume.capture.rigs.session_patterns`); an Arnoldi session: its next pattern
    (:mod:`relume.capture.rigs.session_arnoldi`). An auto session first plans its multiplexing check
    (batch 0, six light patterns), then what the check made it.
    """
    if session.check_pending():
        return _plan_patterns(session)
    if session.patterns is not None and session.patterns["method"] == "arnoldi":
        return _plan_arnoldi(session)
    if session.patterns is not None:
        return _plan_patterns(session)
    step = session.next_step()
    if step.kind == "done":
        return step, None
    folder = session.capture_dir(step.batch, step.kind)
    current = session.measured()
    taken_lights, taken_pixels = session.taken()
    max_rows, max_cols = session.limits()
    add_rows, add_cols = next_batch_sizes(taken_pixels.size, taken_lights.size, batch_rows=session.batch,
                                          batch_cols=session.batch, max_rows=max_rows, max_cols=max_cols)
    H, W, C = session.image_shape
    Ly, Lx = session.light_shape
    if step.kind == "columns":
        lights = next_batch_lights(session.light_shape, current, add_cols, seed=session.seed)
        PW, PH = session.config["projector"]
        items = []
        for j in lights:
            ly, lx = divmod(int(j), Lx)
            u, v = (lx + 0.5) / Lx, (ly + 0.5) / Ly
            items.append({"light": int(j), "name": f"light-{int(j):05d}", "grid": [lx, ly], "plane": [u, v],
                          "projector": [u * PW, v * PH], "pattern": f"patterns/light-{int(j):05d}.png"})
        spec = {"batch": step.batch, "kind": "columns", "items": items,
                "instructions": "for each light, show its pattern and save NAME.exr (HDR) or NAME/ with bracket "
                                "PNGs and NAME/exposures.json {file: seconds}"}
    else:
        columns = np.concatenate([b["columns"] for b in session.batches()], axis=1).astype(np.float32)
        pixels = next_batch_pixels(columns, C, current, add_rows, seed=session.seed, iteration=step.batch)
        items = [{"pixel": int(p), "name": f"pixel-{int(p):06d}", "xy": [int(p) % W, int(p) // W]} for p in pixels]
        spec = {"batch": step.batch, "kind": "rows", "items": items,
                "instructions": "for each pixel, aim the lasers at its surface point and save the dual camera's "
                                "image of the diffuser as NAME.exr or NAME/ brackets"}
    target = folder / BATCH_FILE
    session_write_path(session, target)
    planned = target.exists()
    if planned:  # plan is idempotent: the same plan stays; any other file is not replaced
        require(_read_plan(target) == spec,
                f"batch file {str(target)!r} must be the plan relume capture plan writes for batch {step.batch} "
                f"{step.kind}, it holds something else; move it out of the session, then run plan again")
    if step.kind == "columns":
        _write_patterns(session, folder, spec["items"], tuple(session.config["projector"]))
    if not planned:
        make_session_folder(session, folder)
        atomic_write_json(target, spec)
    return step, folder


def _read_plan(path: Path):
    """A batch.json as JSON, or None if it is not readable JSON."""
    try:
        return read_json_file(path, f"batch file {str(path)!r}")
    except InputError:
        return None


def session_write_path(session: Session, path: Path) -> Path:
    """Check that writing ``path`` stays inside the session: no part of it below the session folder
    is a symlink (a link to another folder would make relume write there) or a non-folder.

    Raises
    ------
    InputError
        Naming the link or file in the way.
    """
    root = Path(session.path)
    rel = Path(path).relative_to(root)
    here = root
    for part in rel.parts:
        here = here / part
        if here.is_symlink():
            raise InputError(f"session path {str(here)!r} must be a folder or file inside the session, it is a "
                             f"symlink to {os.readlink(here)!r}; relume writes no session file through a link")
        if here != Path(path) and here.exists():
            require(here.is_dir(), f"session path {str(here)!r} must be a folder, it is a file")
    return Path(path)


def make_session_folder(session: Session, folder: Path) -> None:
    """``mkdir -p`` inside the session, refusing links on the way (:func:`session_write_path`)."""
    session_write_path(session, folder)
    folder.mkdir(parents=True, exist_ok=True)


def write_plan_files(session: Session, folder: Path, files: dict) -> None:
    """Write a planned step's files ``{path relative to folder: bytes}`` (pattern PNGs, ``patterns.npy``)
    atomically; one already there (from an earlier plan, or one killed before its ``batch.json``) is
    kept when it is the same, else :class:`InputError` naming it: nothing relume did not write is replaced."""
    for name, data in files.items():
        f = session_write_path(session, folder / name)
        if f.exists():
            require(f.is_file() and f.read_bytes() == data,
                    f"pattern file {str(f)!r} must be the one relume capture plan writes, it holds something else; "
                    "move it out of the session, then run plan again")
            continue
        make_session_folder(session, f.parent)
        atomic_write_bytes(f, data)


def _write_patterns(session: Session, folder: Path, items: list[dict], projector: tuple[int, int]) -> None:
    import cv2

    PW, PH = projector
    for it in items:
        f = folder / it["pattern"]
        img = np.zeros((PH, PW), np.uint8)
        x, y = it["projector"]
        x0, y0 = int(round(x - DOT_SIDE / 2)), int(round(y - DOT_SIDE / 2))
        img[max(0, y0): max(0, y0 + DOT_SIDE), max(0, x0): max(0, x0 + DOT_SIDE)] = 255
        ok, buf = cv2.imencode(".png", img)
        session_write_path(session, f)
        if f.exists():  # written by an earlier plan of this batch: kept when it is the same pattern
            require(f.is_file() and f.read_bytes() == buf.tobytes(),
                    f"pattern {str(f)!r} must be the pattern relume capture plan writes for light {it['light']}, "
                    "it holds something else; move it out of the session, then run plan again")
            continue
        make_session_folder(session, f.parent)
        atomic_write_bytes(f, buf.tobytes())


def _read_hdr(cap: CapturedImage, session: Session, which: str, size, *, allow_larger: bool,
              pending_response: dict) -> np.ndarray:
    from ...io.images import read_exr

    C = session.image_shape[2]
    if cap.exr is not None:
        img = read_exr(cap.exr)
        return check_hdr(img, size, repr(str(cap.exr)), channels=C, allow_larger=allow_larger)
    images = read_brackets(cap)
    response = session.response(which)
    if response is None:
        response = pending_response.get(which)
    require(response is not None, "internal: response must be calibrated before merging")
    hdr = merge_brackets(images, cap.times, response)
    return check_hdr(hdr, size, repr(str(cap.brackets[0].parent)), channels=C, allow_larger=allow_larger)


def check_batch_header(spec, where: str) -> tuple[int, str, list]:
    """``(batch, kind, items)`` of a batch.json, or :class:`InputError` naming the file."""
    require(isinstance(spec, dict), f"batch file {where!r} must be a JSON object, got {type(spec).__name__}")
    batch, kind, items = spec.get("batch"), spec.get("kind"), spec.get("items")
    require(is_int(batch) and batch >= 1, f"batch file {where!r}: batch must be an integer >= 1, got {batch!r}")
    require(kind in ("columns", "rows"), f"batch file {where!r}: kind must be 'columns' or 'rows', got {kind!r}")
    require(isinstance(items, list) and items and all(isinstance(it, dict) for it in items),
            f"batch file {where!r}: items must be a non-empty list of objects")
    return int(batch), kind, items


def check_batch_items(session: Session, items: list, kind: str, where: str) -> None:
    """Refuse a batch's items before anything is read or committed.

    Each item must have a plain ``name`` (distinct; a file or folder inside the batch folder, see
    :func:`relume.io.checks.safe_child`) and an integer ``light`` (columns) or ``pixel`` (rows)
    in range, distinct, not already ingested, and no more of them than the session still takes
    (:meth:`Session.limits`). A refused batch leaves the session as it was.

    Raises
    ------
    InputError
        Naming the batch file, the item and the rule.
    """
    key, size = ("light", int(np.prod(session.light_shape))) if kind == "columns" else ("pixel", session.image_shape[0] * session.image_shape[1])
    names = [it.get("name") for it in items]
    for k, it in enumerate(items):
        require(isinstance(it.get("name"), str), f"batch file {where!r}: item {k} must have a string 'name', got {it.get('name')!r}")
        require(is_int(it.get(key)), f"batch file {where!r}: item {k} must have an integer {key!r}, got {it.get(key)!r}")
    require(len(set(names)) == len(names), f"batch file {where!r}: item names must be distinct, got {sorted(n for n in names if names.count(n) > 1)[:3]} repeated")
    index = check_indices(np.asarray([it[key] for it in items], dtype=np.int64), size, f"batch file {where!r}: {key}s")
    taken_lights, taken_pixels = session.taken()
    taken = taken_lights if kind == "columns" else taken_pixels
    again = np.intersect1d(index, taken)
    require(again.size == 0, f"batch file {where!r}: {key}s must not be ingested already, got {key} {int(again[0]) if again.size else ''}")
    max_rows, max_cols = session.limits()
    room = (max_cols - taken_lights.size) if kind == "columns" else (max_rows - taken_pixels.size)
    require(len(items) <= room, f"batch file {where!r} must hold at most {room} {key}s (the session leaves at least one unsampled), got {len(items)}")


def ingest(session: Session, folder) -> dict:
    """Read a capture folder written by :func:`plan` into the session (atomic, idempotent).

    Returns
    -------
    dict
        ``{"batch", "kind", "ingested": bool, "images": int, "iteration": dict or None}``;
        ``ingested`` is False when that batch was already in (nothing changed).

    Raises
    ------
    InputError
        Naming the file, for a missing, unreadable, wrong-size, NaN or negative image, or a folder
        that is not the session's next step. The session is unchanged.
    """
    folder = Path(folder)
    spec_path = folder / BATCH_FILE
    require(spec_path.is_file(), f"batch folder {str(folder)!r} must hold {BATCH_FILE} (written by relume capture plan)")
    spec = read_json_file(spec_path, f"batch file {str(spec_path)!r}")
    if session.auto and isinstance(spec, dict) and spec.get("kind") == CHECK_KIND:  # an auto session's check
        return _ingest_patterns(session, folder, spec, batch=0, kind=CHECK_KIND, plan=session.check_plan())
    if session.patterns is not None:  # light patterns (relume.capture.rigs.session_patterns, session_arnoldi)
        require(isinstance(spec, dict), f"batch file {str(spec_path)!r} must be a JSON object, got {type(spec).__name__}")
        if session.patterns["method"] == "arnoldi":
            return _ingest_arnoldi(session, folder, spec)
        return _ingest_patterns(session, folder, spec)
    batch, kind, items = check_batch_header(spec, str(spec_path))
    target = session.data_file(batch, kind)
    if target.is_file():
        return {"batch": batch, "kind": kind, "ingested": False, "images": len(items), "iteration": None}
    step = session.next_step()
    require((step.batch, step.kind) == (batch, kind),
            f"batch folder {str(folder)!r} holds batch {batch} {kind}, but the session expects "
            + ("nothing more (it is done)" if step.kind == "done" else f"batch {step.batch} {step.kind}"))
    check_batch_items(session, items, kind, str(spec_path))
    H, W, C = session.image_shape
    caps = [find_capture(folder, it["name"]) for it in items]
    which = "prime" if kind == "columns" else "dual"
    pending: dict = {}
    bracketed = [c for c in caps if c.exr is None]
    if bracketed and session.response(which) is None:
        pending[which] = calibrate_response([read_brackets(c) for c in bracketed[:4]], [c.times for c in bracketed[:4]])
    if kind == "columns":
        lights = np.asarray([it["light"] for it in items], np.int64)
        gains = light_gains(session.calibration(), session.light_shape).reshape(-1, C)
        cols = np.empty((H * W * C, len(items)), np.float32)
        for k, cap in enumerate(caps):
            img = _read_hdr(cap, session, which, (W, H), allow_larger=True, pending_response=pending)
            cols[:, k] = (img / gains[lights[k]][None, None, :]).reshape(-1)
        arrays = {"lights": lights, "columns": cols}
        iteration = None
    else:
        pixels = np.asarray([it["pixel"] for it in items], np.int64)
        cal = session.calibration()
        require(cal.dual_size != (0, 0), "session calibration must give the dual camera's size and homography to ingest rows")
        pos = dual_positions(cal, session.light_shape).reshape(-1, 2)
        Ly, Lx = session.light_shape
        footprint = footprint_radius(cal, session.light_shape)
        rows = np.empty((len(items) * C, Ly * Lx), np.float32)
        for k, cap in enumerate(caps):
            img = _read_hdr(cap, session, which, cal.dual_size, allow_larger=False, pending_response=pending)
            rows[k * C:(k + 1) * C] = sample_at(img, pos, footprint).T
        arrays = {"pixels": pixels, "rows": rows}
        iteration = _iteration_record(session, pixels, rows)
        arrays["iteration"] = np.asarray(json.dumps(iteration))
    # Commit: the response first (if newly calibrated; harmless alone), then the one data file.
    make_session_folder(session, session.data_dir)
    session_write_path(session, target)
    if which in pending:
        buf_path = session_write_path(session, session.data_dir / f"response-{which}.npy")
        import io

        b = io.BytesIO()
        np.save(b, pending[which])
        atomic_write_bytes(buf_path, b.getvalue())
    atomic_save_npz(target, **arrays)
    return {"batch": batch, "kind": kind, "ingested": True, "images": len(items), "iteration": iteration}


def _iteration_record(session: Session, new_pixels: np.ndarray, new_rows: np.ndarray) -> dict:
    """The loop's record once this rows batch is in: :func:`relume.capture.paper_loop.iteration_record`, as
    ``relume acquire`` makes it (rows aligned, the paper's stopping kernel, the session's seed)."""
    t0 = time.perf_counter()
    samples = session.measured(new_pixels, new_rows)
    return iteration_record(samples, len(session.batches()), stop_gamma=DEFAULT_STOP_GAMMA, seed=session.seed,
                            align_rows=True, started=t0).record()


@releasing_claims
def finish(session: Session, out, *, gamma="auto", force: bool = False) -> dict:
    """Reconstruct from every complete batch and write the model exactly at ``out`` (absent or a
    relume model, unless ``force``; never inside or over the session, checked before the work).

    Returns
    -------
    dict
        ``{"session", "stopped", "rows", "cols", "images", "gamma", "model", "iterations"}``.
    """
    if session.auto:  # what the check made it, the check's images counted
        from .session_patterns import CHECK_IMAGES

        require(not session.check_pending(), f"session {str(session.path)!r} is not complete: it still has to capture "
                                              "its multiplexing check (relume capture plan, then ingest)")
        result = _finish_after_check(session, out, gamma=gamma, force=force)
        return {**result, "images": int(result["images"]) + CHECK_IMAGES, "check_images": CHECK_IMAGES,
                "multiplexing": session.multiplexing().record()}
    return _finish_after_check(session, out, gamma=gamma, force=force)


def _finish_after_check(session: Session, out, *, gamma="auto", force: bool = False) -> dict:
    """:func:`finish` of a session as it is (an auto session's: what its check made it)."""
    from ...io.atomic import check_output
    from ...core.method import kernel_nystrom
    from ...io.models import save_model

    if session.patterns is not None and session.patterns["method"] == "arnoldi":
        return _finish_arnoldi(session, out, force=force)
    if session.patterns is not None:  # decoded by its pattern method (relume.capture.rigs.session_patterns)
        return _finish_patterns(session, out, force=force)
    check_output(out, "model", inputs=(("session", session.path),), force=force)
    s = session.samples()
    require(s is not None, f"session {str(session.path)!r} must have at least one complete batch (columns and rows) to finish")
    step = session.next_step()
    model = kernel_nystrom(s, gamma=gamma, seed=session.seed)
    history = session.history()
    provenance = {"rig": f"session:{session.path}", "session": session.config, "stopped": step.reason or "unfinished",
                  "gamma": gamma, "method": "kernel-nystrom", "truncation": model.truncation}
    save_model(out, model, history=history, provenance=provenance, force=force)
    return {"session": str(session.path), "stopped": step.reason or None, "rows": len(s.pixels), "cols": len(s.lights),
            "images": len(s.pixels) + len(s.lights), "gamma": float(model.gamma), "model": str(out), "iterations": history}


# ---- a session under light patterns (relume.capture.rigs.session_patterns) -------------------------
def _plan_patterns(session: Session) -> tuple[Step, Path | None]:
    """:func:`plan` of a pattern session: write its one step's folder (idempotent; never over a file
    relume did not write): ``batch.json``, a projector PNG per pattern and ``patterns.npy``
    (:mod:`relume.capture.rigs.session_patterns`); of an auto session before its check, the check's
    step (batch 0, :meth:`~relume.capture.rigs.session.Session.check_plan`).

    Returns
    -------
    (Step, Path or None)
        The step and its folder, or ``(done step, None)`` once the images are in.
    """
    import cv2

    from .session_patterns import projector_image

    step = session.next_step()
    if step.kind == "done":
        return step, None
    plan = session.pattern_plan()
    folder = session.capture_dir(step.batch, step.kind)
    items = [{"pattern": k, "name": f"pattern-{k:04d}", "role": role, "lights_on": int(np.count_nonzero(x)),
              "file": f"patterns/pattern-{k:04d}.png", "sha1": key}
             for k, (x, role, key) in enumerate(zip(plan.patterns, plan.roles, plan.keys))]
    spec = {"batch": step.batch, "kind": step.kind, "method": session.patterns["method"], "images": len(items),
            "items": items, "values": "patterns/patterns.npy",
            "instructions": "for each pattern, show its file on the projector (or light every light on in its row of "
                            "patterns.npy at once) and save NAME.exr (HDR) or NAME/ with bracket PNGs and "
                            "NAME/exposures.json {file: seconds}"}
    target = folder / BATCH_FILE
    session_write_path(session, target)
    planned = target.exists()
    if planned:
        require(_read_plan(target) == spec,
                f"batch file {str(target)!r} must be the plan relume capture plan writes for the {session.patterns['method']} "
                "patterns, it holds something else; move it out of the session, then run plan again")
    files = {}
    for it, x in zip(items, plan.patterns):
        ok, buf = cv2.imencode(".png", projector_image(x, tuple(session.config["projector"]), DOT_SIDE))
        files[it["file"]] = buf.tobytes()
    b = io.BytesIO()
    np.save(b, plan.patterns)
    files[spec["values"]] = b.getvalue()
    write_plan_files(session, folder, files)
    if not planned:
        atomic_write_json(target, spec)
    return step, folder


def _ingest_patterns(session: Session, folder, spec: dict, *, batch: int = 1, kind: str | None = None,
                     plan=None) -> dict:
    """:func:`ingest` of a pattern session: its images into ``data/batch-0001-patterns.npz`` (atomic,
    idempotent); of an auto session's check (``batch`` 0, ``kind`` ``"check"``, its ``plan``), into
    ``data/batch-0000-check.npz``.

    Every image is checked first (missing, unreadable, wrong size, NaN, negative: one error naming
    the file; the session unchanged). ``batch.json`` must list the session's own patterns.

    Returns
    -------
    dict
        ``{"batch", "kind", "ingested", "images", "iteration": None}``.
    """
    from .session_patterns import PATTERNS_KIND

    kind = PATTERNS_KIND if kind is None else kind
    plan = session.pattern_plan() if plan is None else plan
    folder = Path(folder)
    where = str(folder / BATCH_FILE)
    items = spec.get("items")
    require(spec.get("batch") == batch and spec.get("kind") == kind and isinstance(items, list)
            and [it.get("sha1") if isinstance(it, dict) else None for it in items] == list(plan.keys)
            and [it.get("name") for it in items] == [f"pattern-{k:04d}" for k in range(len(plan.keys))],
            f"batch file {where!r} must list this session's {len(plan.keys)} "
            f"{'check' if kind == CHECK_KIND else session.patterns['method']} patterns "
            "as relume capture plan wrote them, it lists others")
    target = session.data_file(batch, kind)
    if target.is_file():
        return {"batch": batch, "kind": kind, "ingested": False, "images": len(items), "iteration": None}
    H, W, C = session.image_shape
    caps = [find_capture(folder, it["name"]) for it in items]
    pending: dict = {}
    bracketed = [c for c in caps if c.exr is None]
    if bracketed and session.response("prime") is None:
        pending["prime"] = calibrate_response([read_brackets(c) for c in bracketed[:4]], [c.times for c in bracketed[:4]])
    images = np.empty((H * W * C, len(items)), np.float32)
    for k, cap in enumerate(caps):
        images[:, k] = _read_hdr(cap, session, "prime", (W, H), allow_larger=True, pending_response=pending).reshape(-1)
    make_session_folder(session, session.data_dir)
    session_write_path(session, target)
    if "prime" in pending:
        b = io.BytesIO()
        np.save(b, pending["prime"])
        atomic_write_bytes(session_write_path(session, session.data_dir / "response-prime.npy"), b.getvalue())
    atomic_save_npz(target, images=images, keys=np.asarray(plan.keys))
    return {"batch": batch, "kind": kind, "ingested": True, "images": len(items), "iteration": None}


def _finish_patterns(session: Session, out, *, force: bool = False) -> dict:
    """:func:`finish` of a pattern session: the images decoded by its method, the lights' gains divided
    out (:func:`relume.capture.rigs.session_patterns.pattern_model_from_images`), written at ``out``.

    Returns
    -------
    dict
        ``{"session", "stopped", "method", "images", "estimated_error", "rows": 0, "cols": 0, "model",
        "gamma": 1.0, "iterations": [], "seconds"}``.
    """
    from ...io.atomic import check_output
    from ...io.models import save_model
    from .session_patterns import pattern_model_from_images

    check_output(out, "model", inputs=(("session", session.path),), force=force)
    M = session.pattern_images()
    require(M is not None, f"session {str(session.path)!r} must have its pattern images ingested to finish "
                           "(relume capture plan, then ingest)")
    t0 = time.perf_counter()
    method, count = session.patterns["method"], int(session.patterns["images"])
    gains = light_gains(session.calibration(), session.light_shape).reshape(-1, session.image_shape[2])
    model = pattern_model_from_images(M, method, count, session.image_shape, session.light_shape, gains=gains, seed=session.seed)
    est = getattr(model, "estimated_error", None)
    est = model.info.get("estimated_error") if est is None else est
    images = getattr(model, "images", None) or model.info.get("images", count)
    provenance = {"rig": f"session:{session.path}", "session": session.config, "stopped": "patterns ingested",
                  "rule": "patterns", "method": method, "images": int(images), "truncation": model.truncation}
    save_model(out, model, history=[], provenance=provenance, force=force)
    return {"session": str(session.path), "stopped": "patterns ingested", "method": method, "images": int(images),
            "estimated_error": None if est is None or not np.isfinite(est) else float(est), "rows": 0, "cols": 0,
            "model": str(out), "gamma": 1.0, "iterations": [], "seconds": time.perf_counter() - t0}


# ---- a session under optical Arnoldi (relume.capture.rigs.session_arnoldi) ---------------------
def _arnoldi_step_spec(batch: int, need: PatternNeeded) -> dict:
    """The ``batch.json`` of step ``batch`` (what :func:`_plan_arnoldi` writes)."""
    prefix = "pattern" if need.kind == LIGHT_PATTERNS else "pixel-pattern"
    items = [{"pattern": k, "name": f"{prefix}-{k:04d}", "file": f"patterns/{prefix}-{k:04d}.png"}
             for k in range(len(need.patterns))]
    if need.kind == LIGHT_PATTERNS:
        how = ("for each pattern, show its file on the projector (or set every light to its value in patterns.npy) "
               "and save the camera's NAME.exr (HDR) or NAME/ with bracket PNGs and NAME/exposures.json {file: seconds}")
    else:
        how = ("for each pattern, show its file (one pixel per model pixel, scaled to the camera's view) on the "
               "projector beside the camera, or light each surface point at its value in patterns.npy, and save the "
               "dual camera's image of the diffuser as NAME.exr or NAME/ brackets")
    return {"batch": int(batch), "kind": need.kind, "method": "arnoldi", "images": len(items), "items": items,
            "values": "patterns/patterns.npy", "instructions": how}


def _arnoldi_pattern_files(session, need: PatternNeeded, spec: dict) -> dict:
    """``{relative path: bytes}`` of a step's pattern images and ``patterns.npy``."""
    import cv2

    from .session_patterns import projector_image

    files = {}
    for it, x in zip(spec["items"], need.patterns):
        if need.kind == LIGHT_PATTERNS:
            img = projector_image(x, tuple(session.config["projector"]), DOT_SIDE)
        else:
            img = np.round(255.0 * np.clip(x, 0.0, 1.0)).astype(np.uint8)
        ok, buf = cv2.imencode(".png", img)
        files[it["file"]] = buf.tobytes()
    b = io.BytesIO()
    np.save(b, np.asarray(need.patterns, np.float32))
    files[spec["values"]] = b.getvalue()
    return files


def _arnoldi_planned_values(folder, spec: dict, need: PatternNeeded, where: str) -> None:
    """Check that a step's folder holds the patterns the replay asks for (``patterns.npy``, within
    :data:`SAME_PATTERN`), or :class:`InputError` naming it."""
    f = folder / spec["values"]
    try:
        P = np.load(f, allow_pickle=False)
    except Exception as exc:  # missing, truncated or foreign
        raise InputError(f"{where}: {str(f)!r} must hold the step's patterns as relume capture plan wrote them ({exc})") from None
    X = np.asarray(need.patterns, np.float64)
    require(P.shape == X.shape and float(np.max(np.abs(P - X))) <= SAME_PATTERN * max(float(np.max(X)), 1e-30),
            f"{where}: {str(f)!r} must hold the patterns relume capture plan writes for this step, it holds others; "
            "move the folder out of the session, then run plan again")


def _plan_arnoldi(session):
    """:func:`relume.capture.rigs.session_steps.plan` of an Arnoldi session: the next step's folder
    (``batch.json``, a PNG per pattern, ``patterns.npy``), idempotent, never over a file relume did not write.

    Returns
    -------
    (Step, Path or None)
        The step and its folder, or ``(done step, None)`` once the capture is complete.
    """
    records, need = session.arnoldi_next()  # one replay for the step and its patterns
    step = arnoldi_step(records, need)
    if step.kind == "done":
        return step, None
    folder = session.capture_dir(step.batch, step.kind)
    spec = _arnoldi_step_spec(step.batch, need)
    target = session_write_path(session, folder / BATCH_FILE)
    if target.exists():  # planned before: kept when it is this step; a file removed since is written again
        require(_read_plan(target) == spec, f"batch file {str(target)!r} must be the plan relume capture plan writes "
                                            f"for Arnoldi step {step.batch}, it holds something else; move it out of "
                                            "the session, then run plan again")
        files = _arnoldi_pattern_files(session, need, spec)
        if (folder / spec["values"]).exists():  # the replay's round-off may differ: compared within SAME_PATTERN
            _arnoldi_planned_values(folder, spec, need, f"batch folder {str(folder)!r}")
        write_plan_files(session, folder, {name: data for name, data in files.items() if not (folder / name).exists()})
        return step, folder
    write_plan_files(session, folder, _arnoldi_pattern_files(session, need, spec))
    atomic_write_json(target, spec)
    return step, folder


def _ingest_arnoldi(session, folder, spec: dict) -> dict:
    """:func:`relume.capture.rigs.session_steps.ingest` of an Arnoldi session: one step's images into
    ``data/batch-KKKK-KIND.npz`` (atomic, idempotent; every image checked first).

    Returns
    -------
    dict
        ``{"batch", "kind", "ingested", "images", "iteration": None}``.
    """
    folder = Path(folder)
    where = f"batch file {str(folder / BATCH_FILE)!r}"
    batch, kind = spec.get("batch"), spec.get("kind")
    require(kind in (LIGHT_PATTERNS, PIXEL_PATTERNS) and isinstance(batch, int) and batch >= 1,
            f"{where} must be a step of an Arnoldi session ({LIGHT_PATTERNS} or {PIXEL_PATTERNS}), got {kind!r}")
    if session.data_file(batch, kind).is_file():
        return {"batch": batch, "kind": kind, "ingested": False, "images": int(spec.get("images") or 0), "iteration": None}
    records, need = session.arnoldi_next()
    require(need is not None and (batch, kind) == (len(records) + 1, need.kind),
            f"batch folder {str(folder)!r} holds step {batch} {kind}, but the session expects "
            + ("nothing more (it is done)" if need is None else f"step {len(records) + 1} {need.kind}"))
    require(spec == _arnoldi_step_spec(batch, need), f"{where} must be the plan relume capture plan wrote for this step")
    _arnoldi_planned_values(folder, spec, need, f"batch folder {str(folder)!r}")
    H, W, C = session.image_shape
    which = "prime" if kind == LIGHT_PATTERNS else "dual"
    caps = [find_capture(folder, it["name"]) for it in spec["items"]]
    pending: dict = {}
    bracketed = [c for c in caps if c.exr is None]
    if bracketed and session.response(which) is None:
        pending[which] = calibrate_response([read_brackets(c) for c in bracketed[:4]], [c.times for c in bracketed[:4]])
    if kind == LIGHT_PATTERNS:
        images = np.stack([_read_hdr(c, session, which, (W, H), allow_larger=True, pending_response=pending).reshape(-1)
                           for c in caps]).astype(np.float32)
    else:
        cal = session.calibration()
        pos = dual_positions(cal, session.light_shape).reshape(-1, 2)
        footprint = footprint_radius(cal, session.light_shape)
        images = np.stack([sample_at(_read_hdr(c, session, which, cal.dual_size, allow_larger=False, pending_response=pending),
                                     pos, footprint).T for c in caps]).astype(np.float32)  # (k, C, n)
    target = session.data_file(batch, kind)
    make_session_folder(session, session.data_dir)
    session_write_path(session, target)
    if which in pending:
        b = io.BytesIO()
        np.save(b, pending[which])
        atomic_write_bytes(session_write_path(session, session.data_dir / f"response-{which}.npy"), b.getvalue())
    atomic_write_bytes(target, record_bytes(Record(kind, np.asarray(need.patterns, np.float32), images)))
    return {"batch": batch, "kind": kind, "ingested": True, "images": len(caps), "iteration": None}


def _finish_arnoldi(session, out, *, force: bool = False) -> dict:
    """:func:`relume.capture.rigs.session_steps.finish` of an Arnoldi session: the whole capture
    replayed, the dual images aligned, the probes' estimate, the lights' gains divided out
    (:func:`relume.capture.rigs.session_arnoldi.arnoldi_session_model`), written at ``out``.

    Returns
    -------
    dict
        ``{"session", "stopped", "method", "images", "estimated_error", "dual_scales", "rows": 0,
        "cols": 0, "model", "gamma": 1.0, "iterations": [], "seconds"}``.
    """
    from ...io.atomic import check_output
    from ...io.models import save_model
    from .session_arnoldi import arnoldi_session_model

    check_output(out, "model", inputs=(("session", session.path),), force=force)
    t0 = time.perf_counter()
    records = session.arnoldi_records()
    gains = light_gains(session.calibration(), session.light_shape).reshape(-1, session.image_shape[2])
    model = arnoldi_session_model(records, int(session.patterns["images"]), gains, session.image_shape,
                                  session.light_shape, seed=session.seed)
    images, est = int(model.images), float(model.estimated_error)
    provenance = {"rig": f"session:{session.path}", "session": session.config, "stopped": "patterns ingested",
                  "rule": "patterns", "method": "arnoldi", "images": images, "truncation": model.truncation}
    save_model(out, model, history=[], provenance=provenance, force=force)
    return {"session": str(session.path), "stopped": "patterns ingested", "method": "arnoldi", "images": images,
            "estimated_error": est if np.isfinite(est) else None, "dual_scales": model.info["dual_scales"],
            "rows": 0, "cols": 0, "model": str(out), "gamma": 1.0, "iterations": [], "seconds": time.perf_counter() - t0}
