"""What a capture loop has measured so far, and its checkpoint file: enough to resume it.

:class:`AcquisitionState` (the samples so far and the history of :class:`Iteration` records) can be
saved after every iteration with :func:`save_checkpoint` and passed back to either loop of
``relume acquire`` (:func:`relume.capture.paper_loop.acquire`,
:func:`relume.capture.target_loop.acquire_to_target`) as ``resume``; since the light and pixel
choices are deterministic given the seed and what is already sampled, a resumed loop continues
exactly as an uninterrupted one would. :func:`load_checkpoint` validates a file before anything
reads it; :func:`check_resume` and :func:`check_resume_settings` refuse a checkpoint of another
rig or other settings, :func:`rig_identity` is what a checkpoint records to tell rigs apart.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..io.atomic import publish, recover_before_read
from ..io.markers import marker_array
from ..errors import InputError, require
from ..io.checks import is_int
from ..core.samples import Samples

#: Format tag and version of a loop checkpoint (the samples so far, not a model).
CHECKPOINT_FORMAT = "relume-acquire-checkpoint"

CHECKPOINT_VERSION = 1


@dataclass(frozen=True)
class Iteration:
    """One pass of Figure 3's loop: the samples after a batch and the stopping statistics.

    Attributes
    ----------
    iteration : int
        1 for the first batch.
    rows : int
        ``r``: pixels sampled so far (each gives C rows of the matrix).
    cols : int
        ``c``: lights sampled so far.
    gamma : float
        The kernel exponent the stopping rule estimated from ``A``.
    rank_factor : float
        ``e_r`` of ``f(A)`` (eq 12).
    ratio : float
        ``e_r / min(r, c)``, compared with ε.
    rank_fA : int
        Rank of ``f(A)`` at 95 % energy (section 5.1).
    seconds : float
        Wall time of this iteration: capture, pixel selection and kernel estimation.
    capture_seconds : float
        The part spent in the rig's ``columns`` and ``rows``.
    estimated_error, method : float and str, or None
        The target rule's: the model's estimate of eq 15 against the clean transport and its method.
    estimated_noise : float or None
        The target rule's: the captures' relative noise (:mod:`relume.core.noise_estimate`).
    """

    iteration: int
    rows: int
    cols: int
    gamma: float
    rank_factor: float
    ratio: float
    rank_fA: int
    seconds: float
    capture_seconds: float
    estimated_error: float | None = None
    method: str | None = None
    estimated_noise: float | None = None

    def record(self) -> dict:
        """The iteration as a JSON-ready dict (the ``iterations`` entries of ``acquire --json``).

        ``estimated_error`` and ``method`` (the target rule's, :func:`relume.capture.target_loop.acquire_to_target`) only where set.
        """
        out = asdict(self)
        for key in ("estimated_error", "method", "estimated_noise"):
            if out[key] is None:
                del out[key]
        return out


@dataclass(frozen=True)
class AcquisitionState:
    """What a loop has measured so far: enough to resume it.

    Attributes
    ----------
    samples : Samples or None
        None before the first batch.
    history : tuple of Iteration
    pattern_check : dict or None
        The default's multiplexing check on a pattern rig, where it ran
        (:meth:`relume.core.multiplexing.MultiplexingCheck.record`): its ``images`` count toward the budget.
    """

    samples: Samples | None = None
    history: tuple = ()
    pattern_check: dict | None = None


def check_resume(state: AcquisitionState, rig, *, symmetric: bool) -> None:
    """Raise :class:`InputError` unless a checkpoint's samples fit the rig."""
    s = state.samples
    require(tuple(s.image_shape) == tuple(rig.image_shape) and tuple(s.light_shape) == tuple(rig.light_shape),
            f"checkpoint must match the rig's image {tuple(rig.image_shape)} and lights {tuple(rig.light_shape)}, "
            f"got image {tuple(s.image_shape)} and lights {tuple(s.light_shape)}")
    require(bool(s.symmetric) == bool(symmetric), f"checkpoint must have symmetric={symmetric}, got {s.symmetric}")
    require(len(state.history) >= 1 and state.history[-1].cols == len(s.lights),
            "checkpoint history must end at its samples' light count")


def save_checkpoint(path, state: AcquisitionState, *, settings: dict | None = None, force: bool = False) -> None:
    """Write the loop's state to ``path`` (``.npz``, marked ``relume_output = "checkpoint"``) through
    :func:`relume.io.atomic.publish`: temporary file, fsync, rename; a file that is not a relume
    checkpoint is refused unless ``force``.

    Parameters
    ----------
    path : str or PathLike
    state : AcquisitionState
        Must hold samples (after at least one iteration).
    settings : dict, optional
        The loop's settings (seed, batches, ...), checked on resume by the caller.
    """
    s = state.samples
    require(s is not None, "checkpoint needs at least one captured batch")
    p = Path(path)
    meta = {
        "format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION,
        "image_shape": list(s.image_shape), "light_shape": list(s.light_shape), "symmetric": bool(s.symmetric),
        "history": [it.record() for it in state.history], "settings": settings or {},
    }
    if state.pattern_check is not None:
        meta["pattern_check"] = state.pattern_check
    arrays = {"columns": s.columns, "pixels": s.pixels, "lights": s.lights, "meta": np.asarray(json.dumps(meta)),
              "relume_output": marker_array("checkpoint")}
    if not s.symmetric:
        arrays["rows"] = s.rows
    if s.column_noise is not None:
        arrays["column_noise"] = s.column_noise
    with publish(p, "checkpoint", force=force, what="--checkpoint") as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)


#: The fields of an :class:`Iteration` record and the JSON types a checkpoint may hold for them.
_ITERATION_INTS = ("iteration", "rows", "cols", "rank_fA")
_ITERATION_FLOATS = ("gamma", "rank_factor", "ratio", "seconds", "capture_seconds")


def _iteration_from_record(record, k: int, where: str) -> Iteration:
    """An :class:`Iteration` from a checkpoint's history entry ``k`` (0-based), checked."""
    fields = set(_ITERATION_INTS + _ITERATION_FLOATS)
    optional = {}
    if isinstance(record, dict):  # the target rule's fields (acquire_to_target)
        record = dict(record)
        for key in ("estimated_error", "estimated_noise"):
            if key in record:
                v = record.pop(key)
                require(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)),
                        f"{where}: history entry {k + 1}: {key} must be a number, got {v!r}")
                optional[key] = v
        if "method" in record:
            v = record.pop("method")
            require(isinstance(v, str) and len(v) <= 40, f"{where}: history entry {k + 1}: method must be a short string, got {str(v)[:40]!r}")
            optional["method"] = v
    require(isinstance(record, dict) and set(record) == fields,
            f"{where}: history entry {k + 1} must be an iteration record with fields {sorted(fields)}, got {str(record)[:120]}")
    for key in _ITERATION_INTS:
        require(is_int(record[key]) and record[key] >= 0, f"{where}: history entry {k + 1}: {key} must be an integer >= 0, got {record[key]!r}")
    for key in _ITERATION_FLOATS:
        v = record[key]
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and (key in ("rank_factor", "ratio") or np.isfinite(v))
        require(ok, f"{where}: history entry {k + 1}: {key} must be a number, got {v!r}")
    require(record["iteration"] == k + 1, f"{where}: history entry {k + 1} must be iteration {k + 1}, got {record['iteration']}")
    return Iteration(**{key: record[key] for key in _ITERATION_INTS + _ITERATION_FLOATS}, **optional)


def load_checkpoint(path) -> tuple[AcquisitionState, dict]:
    """Read and validate a checkpoint written by :func:`save_checkpoint`.

    Checked: the file is an ``.npz`` holding ``meta``, ``columns``, ``pixels``, ``lights`` (and
    ``rows`` unless symmetric; ``column_noise`` where the rig measured it), each member's claimed size against memory before it is read; the
    meta JSON (bounded depth) has this format and version, shapes, a history of iteration records
    numbered 1, 2, ... whose last one counts the samples, and settings; the arrays have integer
    indices in range and distinct, float values finite and non-negative, consistent shapes
    (:meth:`Samples.validate`).

    Returns
    -------
    state : AcquisitionState
    settings : dict

    Raises
    ------
    InputError
        If the file is not a checkpoint of this version or is damaged.
    """
    from ..io.checks import check_int_list, parse_json, read_npz_member

    where = f"checkpoint {str(path)!r}"
    recover_before_read(path)
    require(Path(path).is_file(), f"{where} must be a file written by relume acquire --checkpoint")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("meta", "columns", "pixels", "lights") if k not in z.files]
            require(not missing, f"{where} must hold arrays meta, columns, pixels and lights, missing {missing}")
            a = {k: read_npz_member(z, k, where) for k in ("meta", "columns", "pixels", "lights", "rows", "column_noise")
                 if k in z.files}
    except InputError:
        raise
    except Exception as exc:  # zipfile.BadZipFile, OSError, EOFError, ValueError
        raise InputError(f"{where} must be an acquire checkpoint (.npz), could not read it ({exc})") from None
    require(a["meta"].ndim == 0 and a["meta"].dtype.kind in "US", f"{where}: meta must be a JSON string")
    meta = parse_json(str(a["meta"]), f"{where}: meta", constants=True)
    require(isinstance(meta, dict) and meta.get("format") == CHECKPOINT_FORMAT and is_int(meta.get("version"))
            and meta.get("version") == CHECKPOINT_VERSION,
            f"{where} must be {CHECKPOINT_FORMAT!r} version {CHECKPOINT_VERSION}, "
            f"got {meta.get('format') if isinstance(meta, dict) else meta!r} version {meta.get('version') if isinstance(meta, dict) else None!r}")
    image_shape = check_int_list(meta.get("image_shape"), f"{where}: image_shape", lengths=(3,))
    light_shape = check_int_list(meta.get("light_shape"), f"{where}: light_shape", lengths=(1, 2))
    symmetric = meta.get("symmetric")
    require(isinstance(symmetric, bool), f"{where}: symmetric must be true or false, got {symmetric!r}")
    require(isinstance(meta.get("history"), list) and meta["history"], f"{where}: history must be a non-empty list of iterations")
    require(isinstance(meta.get("settings", {}), dict), f"{where}: settings must be a JSON object")
    history = tuple(_iteration_from_record(it, k, where) for k, it in enumerate(meta["history"]))
    for name, kinds in (("columns", "f"), ("rows", "f"), ("column_noise", "f"), ("pixels", "iu"), ("lights", "iu")):
        if name in a:
            require(a[name].dtype.kind in kinds, f"{where}: {name} must be {'floating point' if kinds == 'f' else 'integers'}, got dtype {a[name].dtype}")
    require(symmetric or "rows" in a, f"{where} must hold rows (it is not symmetric)")
    columns = np.asarray(a["columns"], dtype=np.float32)
    rows = None if symmetric else np.asarray(a["rows"], dtype=np.float32)
    pixels, lights = a["pixels"].astype(np.int64), a["lights"].astype(np.int64)
    try:
        # the target rule's captures start with columns alone (acquire_to_target)
        noise = np.asarray(a["column_noise"], dtype=np.float32) if "column_noise" in a else None
        samples = Samples(columns, rows, pixels, lights, image_shape, light_shape, symmetric,
                          column_noise=noise).validate(rows_required=False)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
    last = history[-1]
    require(last.cols == len(lights) and (symmetric or last.rows == len(pixels)),
            f"{where}: its last iteration must count its samples (r={len(pixels)}, c={len(lights)}), got r={last.rows}, c={last.cols}")
    check = meta.get("pattern_check")
    if check is not None:
        from ..core.multiplexing import MultiplexingCheck

        try:
            check = MultiplexingCheck.from_record(check).record()
        except (TypeError, KeyError, ValueError, AttributeError):
            raise InputError(f"{where}: pattern_check must be a multiplexing check's record, got {str(check)[:80]}") from None
    return AcquisitionState(samples, history, check), meta.get("settings", {})


def rig_identity(rig_spec: str, opened) -> dict:
    """What a checkpoint records to tell the rig it was made on from another of the same shape.

    A dataset: its content hash (:func:`relume.io.datasets.dataset_identity`), and the noise added
    to its images where the spec asks for it (``noise=S,noise_seed=N``); a scene: its spec and
    the renderer's parameters (scene, size, spp, seed, light plane); a capture session: its folder
    and settings; any other rig: its spec and description.
    """
    scheme, _, rest = str(rig_spec).partition(":")
    if scheme == "dataset":
        from ..io.datasets import dataset_identity
        from .rigs.specs import split_dataset_spec

        identity = dataset_identity(split_dataset_spec(rest, str(rig_spec))[0])
        noise = (opened.description or {}).get("noise")
        return identity if noise is None else {**identity, "noise": json.loads(json.dumps(noise, default=str))}
    identity = {"kind": scheme, "spec": str(rig_spec), "description": opened.description}
    if scheme == "session":
        identity["path"] = str(Path(rest).resolve())
    return json.loads(json.dumps(identity, default=str))


def check_resume_settings(saved: dict, settings: dict, checkpoint) -> None:
    """Raise :class:`InputError` unless a checkpoint's settings are this run's.

    The rig's identity is compared without the dataset's path (a dataset moved or copied is the
    same dataset); the message names what differs. A checkpoint made before the sample choice
    was removed records ``selection``: ``"paper"`` is this run's choice, ``"volume"`` is refused.
    """
    where = f"checkpoint {str(checkpoint)!r}"
    if saved.get("selection") == "volume":
        raise InputError(f"{where} was made with the volume-maximising sample choice (--selection volume), which "
                         "relume no longer has; use another --checkpoint file")
    if saved.get("selection") == "paper":
        saved = {k: v for k, v in saved.items() if k != "selection"}

    def comparable(d: dict) -> dict:
        d = json.loads(json.dumps(d, default=str))
        rig = d.get("rig")
        if isinstance(rig, dict) and rig.get("kind") == "dataset":
            d["rig"] = {k: v for k, v in rig.items() if k != "path"}
        return d

    a, b = comparable(saved), comparable(settings)
    if a == b:
        return
    old, new = saved.get("rig"), settings.get("rig")
    if isinstance(new, dict) and comparable({"rig": old}) != comparable({"rig": new}):
        if new.get("kind") == "dataset" and isinstance(old, dict) and old.get("kind") == "dataset":
            if old.get("content") == new.get("content"):  # the same matrix under other noise (noise=S,noise_seed=N)
                raise InputError(f"{where} must resume with the noise it was made with, {old.get('noise')}, got "
                                 f"{new.get('noise')}; use another --checkpoint file")
            raise InputError(f"{where} must resume on the dataset it was made on, {old.get('path')!r} (content "
                             f"{str(old.get('content'))[:12]}), got {new.get('path')!r} (content {new['content'][:12]}); "
                             "use another --checkpoint file")
        what = old.get("spec", old.get("path", old)) if isinstance(old, dict) else old
        raise InputError(f"{where} must resume on the rig it was made on, {str(what)[:120]!r}, got "
                         f"{str(new.get('spec', new.get('path')))[:120]!r}; use another --checkpoint file")
    keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    diffs = ", ".join(f"{k} {str(a.get(k))[:40]} (now {str(b.get(k))[:40]})" for k in keys)
    raise InputError(f"{where} must come from the same rig and settings, got {diffs}; use another --checkpoint file")
