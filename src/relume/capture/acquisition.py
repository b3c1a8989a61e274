"""An acquisition from a rig spec to a model on disk: what ``relume acquire`` runs.

It opens a rig by its spec (:func:`relume.capture.rigs.registry.open_rig`), runs the loop of
Figure 3 (:func:`relume.capture.paper_loop.acquire`) or the target rule
(:func:`relume.capture.target_loop.acquire_to_target`) with checkpoints
(:mod:`relume.capture.checkpoint`), and writes the model. It sits above both the loops and the rig
registry (a capture session's rig drives the same loop), so the imports run one way:
``paper_loop, target_loop <- rigs <- acquisition``.
"""

from __future__ import annotations

import json
from typing import Callable

import numpy as np

from ..io.claims import releasing_claims
from ..errors import check_seed, require
from ..core.method import parse_gamma
from .checkpoint import (AcquisitionState, Iteration, check_resume_settings, load_checkpoint, rig_identity,
                         save_checkpoint)
from .paper_loop import DEFAULT_BATCH, DEFAULT_EPS, acquire
from .pattern_capture import PATTERN_METHODS
from .target_loop import (DEFAULT_MAX_IMAGES, DEFAULT_TARGET_BATCH, DEFAULT_TARGET_ERROR, STOPPED_NOISE_FLOOR,
                          TARGET_METHODS, acquire_to_target, noise_floor)

#: The stopping rules of ``relume acquire``: the held-out estimate reaching a target (the default),
#: or the paper's rank rule e_r / min(r, c) < ε (Figure 3; chosen by ``--eps`` or ``--max-samples``).
RULE_TARGET = "target-error"
RULE_PAPER = "paper"


def _scene_of(description) -> str | None:
    if isinstance(description, dict):
        d = description
    else:
        try:
            d = json.loads(description) if description else {}
        except ValueError:
            return None
    return d.get("scene") if isinstance(d, dict) and isinstance(d.get("scene"), str) else None


def check_truth_for_rig(truth, rig, *, where: str, rig_description: dict | None = None) -> None:
    """Refuse a truth that is not of this rig's matrix: its image and light shapes, and its scene.

    The renders' sampler settings (``spp``, ``seed``, ``row_spp``) may differ: the truth is then an
    independent, differently noisy measurement of the same matrix.

    Parameters
    ----------
    truth : PartialTruth or Dataset
    rig : Rig
    where : str, keyword-only
        How the truth is named in the message (``--truth 'PATH'``).
    rig_description : dict, optional
        The rig's provenance (:class:`relume.capture.rigs.base.OpenedRig`); its ``scene`` must
        equal the truth's where both name one.

    Raises
    ------
    InputError
    """
    image_shape, light_shape = tuple(rig.image_shape), tuple(rig.light_shape)
    require(tuple(truth.image_shape) == image_shape and tuple(truth.light_shape) == light_shape,
            f"{where} must match the rig's image (H, W, C) = {image_shape} and lights {light_shape}, "
            f"got image {tuple(truth.image_shape)} and lights {tuple(truth.light_shape)}")
    mine, theirs = _scene_of(rig_description or {}), _scene_of(getattr(truth, "description", ""))
    require(mine is None or theirs is None or mine == theirs,
            f"{where} must be rendered from the rig's scene {mine!r}, got scene {theirs!r}")


def progress_line(it: Iteration, eps: float | None) -> str:
    """One line per iteration for stderr."""
    if eps is None:
        est = "none yet" if it.estimated_error is None else f"{it.estimated_error:.4f}"
        return (f"iteration {it.iteration}: r={it.rows} c={it.cols} method {it.method} estimated error {est} "
                f"{it.seconds:.2f} s")
    return (f"iteration {it.iteration}: r={it.rows} c={it.cols} gamma={it.gamma:.4g} e_r={it.rank_factor:.4g} "
            f"e_r/min(r,c)={it.ratio:.4f} (eps {eps:g}) rank f(A)={it.rank_fA} {it.seconds:.2f} s")


@releasing_claims
def run_acquire(rig_spec: str, out, *, batch: int | None = None, eps: float | None = None,
                max_samples: int | None = None, seed: int | None = None, gamma="auto", stop_gamma="paper",
                truth: str | None = None, symmetric: bool | None = None, checkpoint: str | None = None,
                progress: Callable[[str], None] | None = None,
                force: bool = False, target_error: float | None = None, max_images: int | None = None,
                method: str = "default") -> dict:
    """Open a rig, run :func:`acquire`, write the model exactly at ``out`` and return the record.

    Parameters
    ----------
    rig_spec : str
        ``dataset:PATH``, ``scene:NAME[,...]`` or ``session:DIR`` (:func:`relume.capture.rigs.registry.open_rig`).
    out : str or PathLike
        The model store to write (atomically, by :func:`relume.io.models.save_model`).
    batch, eps, seed : keyword-only, optional
        Pixels and lights per batch, ε, seed; when None, the rig's own settings (a capture
        session's) or the paper's defaults (10, 0.05) and seed 0. Under the target rule ``batch``
        is the images per iteration (default 20).
    target_error, max_images, method : keyword-only, optional
        The target rule (:func:`relume.capture.target_loop.acquire_to_target`), the default unless ``eps``
        or ``max_samples`` is given or the rig's settings hold an ε (a capture session's): stop when
        the held-out estimate reaches ``target_error`` (default 0.05), at ``max_images`` (default
        400) or when it stops improving; ``method`` ``default`` chooses between interpolation and
        kernel Nyström, ``interpolation`` or ``kernel-nystrom`` forces one. A pattern method
        (``arnoldi``, ``compressive``, ``hadamard``, :data:`relume.capture.pattern_capture.PATTERN_METHODS`)
        takes ``max_images`` images under its patterns in one pass instead (:func:`run_pattern_acquire`).
    truth : str, keyword-only, optional
        A ground-truth dataset for eq 15 (else the rig's own matrix, if it knows it), or a partial
        truth (test lights and pixels only, :func:`relume.io.datasets.load_partial_truth`): eq 15
        over its entries with a bootstrap interval (``relative_error_interval``).
    symmetric : bool or None, keyword-only
        Override the rig's own symmetric flag.
    checkpoint : str, keyword-only, optional
        A ``.npz`` file saved after every iteration; if it exists the loop resumes from it.
    progress : callable str -> None, keyword-only, optional
    force : bool, keyword-only
        Replace ``out`` (and the checkpoint) even when not relume's; ``out`` and the checkpoint are
        checked before the rig is opened (:func:`relume.io.atomic.check_output`), and neither may be
        an input (the rig's dataset or session, ``truth``) or the other.

    Returns
    -------
    dict
        ``{"rig", "iterations", "rule", "stopped", "method", "rows", "cols", "images", "gamma", "model",
        "estimated_error", "relative_error", ...}`` (``relative_error`` None when no full matrix is known).
    """
    from ..core.metrics import model_relative_error
    from ..io.models import save_model
    from .rigs.registry import open_rig

    gamma, stop_gamma = parse_gamma(gamma), parse_gamma(stop_gamma, "stop-gamma")
    from ..io.atomic import check_output
    from ..io.markers import is_output

    scheme, _, where = str(rig_spec).partition(":")
    inputs = [("--rig " + str(rig_spec), where)] if scheme in ("dataset", "session") else []
    inputs.append(("--truth", truth))
    check_output(out, "model", inputs=inputs + [("--checkpoint", checkpoint)], force=force)
    if checkpoint is not None:
        check_output(checkpoint, "checkpoint", inputs=inputs + [("-o", out)], force=force, what="--checkpoint")
    opened = open_rig(rig_spec)
    rig = opened.rig
    rule = RULE_PAPER if (eps is not None or max_samples is not None or "eps" in opened.settings) else RULE_TARGET
    require(rule == RULE_TARGET or (target_error is None and max_images is None and method == "default"),
            "--target-error, --max-images and --method are the target rule's, --eps and --max-samples the paper's: "
            f"give one rule's options, got eps={eps}, max_samples={max_samples}, target_error={target_error}, "
            f"max_images={max_images}, method={method}")
    if rule == RULE_TARGET and method in PATTERN_METHODS:
        require(target_error is None and batch is None and checkpoint is None,
                f"method {method} takes --max-images images under its patterns in one pass: --target-error, --batch "
                f"and --checkpoint are the loop's, got target_error={target_error}, batch={batch}, checkpoint={checkpoint}")
        return run_pattern_acquire(opened, out, method=method, max_images=DEFAULT_MAX_IMAGES if max_images is None else max_images,
                                   seed=check_seed(opened.settings.get("seed", 0) if seed is None else seed, "--seed"),
                                   truth=truth, symmetric=symmetric, progress=progress, force=force)
    if rule == RULE_TARGET:
        require(method in TARGET_METHODS, f"method must be one of {', '.join(TARGET_METHODS + PATTERN_METHODS)}, got {method!r}")
        target_error = DEFAULT_TARGET_ERROR if target_error is None else float(target_error)
        max_images = DEFAULT_MAX_IMAGES if max_images is None else int(max_images)
        require(np.isfinite(target_error) and 0 < target_error < 1, f"target-error must be a number in (0, 1), got {target_error}")
        require(max_images >= 2, f"max-images must be >= 2, got {max_images}")
        batch = DEFAULT_TARGET_BATCH if batch is None else int(batch)
        require(batch >= 2, f"batch must be >= 2 images under the target rule, got {batch}")
    else:
        batch = int(opened.settings.get("batch", DEFAULT_BATCH)) if batch is None else int(batch)
    eps = float(opened.settings.get("eps", DEFAULT_EPS)) if eps is None else float(eps)
    seed = check_seed(opened.settings.get("seed", 0) if seed is None else seed, "--seed")
    sym = opened.symmetric if symmetric is None else bool(symmetric)
    truth_matrix = partial = None
    if truth is not None:
        from ..io.datasets import PartialTruth, load_truth

        ds = load_truth(truth)
        check_truth_for_rig(ds, rig, where=f"truth {str(truth)!r}", rig_description=opened.description)
        if isinstance(ds, PartialTruth):  # test lights (and pixels) only: eq 15 over them, with an interval
            partial = ds
        else:
            truth_matrix = ds.matrix
    elif opened.truth is not None:
        truth_matrix = opened.truth
    settings = {"rig_image_shape": list(rig.image_shape), "rig_light_shape": list(rig.light_shape), "batch": int(batch),
                "seed": int(seed), "stop_gamma": stop_gamma, "symmetric": sym}
    if rule == RULE_TARGET:  # a checkpoint resumes under the rule and method it was made with
        settings.update({"rule": rule, "method": method})
    if checkpoint is not None:
        settings["rig"] = rig_identity(rig_spec, opened)
    resume = None
    if checkpoint is not None and is_output(checkpoint, "checkpoint"):  # else check_output refused it, or --force
        resume, saved = load_checkpoint(checkpoint)
        check_resume_settings(saved, settings, checkpoint)
        if progress is not None:
            progress(f"resuming from {checkpoint}: {len(resume.history)} iterations, "
                     f"r={len(resume.samples.pixels)} c={len(resume.samples.lights)}")

    def on_iteration(it: Iteration, state: AcquisitionState) -> None:
        if checkpoint is not None:
            save_checkpoint(checkpoint, state, settings=settings, force=force)
        if progress is not None:
            progress(progress_line(it, eps if rule == RULE_PAPER else None))

    if rule == RULE_TARGET:
        result = acquire_to_target(rig, target_error=target_error, max_images=max_images, batch=batch, method=method,
                                   seed=seed, gamma=gamma, symmetric=sym, light_positions=opened.light_positions,
                                   resume=resume, on_iteration=on_iteration, progress=progress)
    else:
        result = acquire(rig, batch_rows=batch, batch_cols=batch, eps=eps, max_samples=max_samples, seed=seed,
                         stop_gamma=stop_gamma, gamma=gamma, symmetric=sym, light_positions=opened.light_positions,
                         resume=resume, on_iteration=on_iteration)
    model = result.model
    chosen = model.method or "kernel-nystrom"
    history = [it.record() for it in result.history]
    provenance = {"rig": rig_spec, "rig_description": opened.description, "seed": int(seed), "batch": int(batch),
                  "rule": rule, "stopped": result.stopped, "method": chosen, "gamma": gamma,
                  "truncation": model.truncation}
    if rule == RULE_TARGET:
        provenance.update({"target_error": target_error, "max_images": max_images, "forced_method": method})
        if "multiplexing" in model.info:
            provenance["multiplexing"] = model.info["multiplexing"]
    else:
        provenance.update({"eps": float(eps), "max_samples": max_samples, "stop_gamma": stop_gamma})
    floor = None
    if rule == RULE_TARGET and result.stopped == STOPPED_NOISE_FLOOR:
        floor = noise_floor(result.history, max_images - result.extra_images)
    if progress is not None:
        taken = (f"{result.images} images ({result.extra_images} under patterns)" if result.extra_images
                 else f"r={result.rows} c={result.cols}")
        progress(f"stopped ({result.stopped}) at {taken}; model gamma={model.gamma:.4g}, writing {out}")
        if floor is not None:
            progress(f"noise floor: the target {target_error:g} is below what the captures' noise "
                     f"({float('nan') if model.estimated_noise is None else model.estimated_noise:.3g} per image) allows within {max_images} images; "
                     f"estimated floor {floor:.3g}")
    save_model(out, model, history=history, provenance=provenance, force=force)
    error = None
    partial_error = None
    if partial is not None:
        from ..core.metrics import model_partial_error

        partial_error = model_partial_error(model, partial)
        error = partial_error["relative_error"]
    elif truth_matrix is not None:
        error = model_relative_error(model, truth_matrix())  # makes every block once
    else:
        model.count_clipped()  # one pass over the reconstruction, as the held-out fit's blow-up score makes
    estimated = model.estimated_error
    return {"rig": rig_spec, "iterations": history, "rule": rule, "stopped": result.stopped, "method": chosen,
            "estimated_error": None if estimated is None else float(estimated), "rows": result.rows,
            "estimated_noise": model.estimated_noise, "estimated_error_interval": model.estimated_error_interval,
            "noise_floor": floor,
            "cols": result.cols, "images": result.images, "gamma": float(model.gamma), "model": str(out),
            "relative_error": error, "bound": model.bound, "clipped_entries": model.clipped_entries,
            **({"relative_error_interval": partial_error["relative_error_interval"], "partial_truth": partial_error}
               if partial_error is not None else {}),
            **({"multiplexing": model.info["multiplexing"]} if "multiplexing" in model.info else {})}


def _truth_of(opened, truth):
    """``(full matrix callable or None, partial truth or None)`` for eq 15 after an acquisition."""
    if truth is not None:
        from ..io.datasets import PartialTruth, load_truth

        ds = load_truth(truth)
        check_truth_for_rig(ds, opened.rig, where=f"truth {str(truth)!r}", rig_description=opened.description)
        return (None, ds) if isinstance(ds, PartialTruth) else (ds.matrix, None)
    return opened.truth, None


def run_pattern_acquire(opened, out, *, method: str, max_images: int, seed: int = 0, truth: str | None = None,
                        symmetric: bool | None = None, progress: Callable[[str], None] | None = None,
                        force: bool = False) -> dict:
    """``relume acquire --method arnoldi|compressive|hadamard``: ``max_images`` images under the
    method's patterns (:func:`relume.capture.pattern_capture.capture_patterns_estimated`, with its
    held-out estimate), written as a pattern model (:func:`relume.io.models.save_model`).

    Parameters
    ----------
    opened : OpenedRig
        The rig (``patterns``; ``pixel_patterns`` for ``arnoldi`` unless symmetric), checked
        outputs already (:func:`run_acquire`).
    out, truth, progress, force
        As :func:`run_acquire`.
    method : one of :data:`relume.capture.pattern_capture.PATTERN_METHODS`
    max_images : int
        The images to take (>= 2).
    seed : int, keyword-only
        The compressive patterns' draw and the held-out split.
    symmetric : bool or None, keyword-only
        Override the rig's own flag (``arnoldi`` runs Lanczos on light patterns when symmetric).

    Returns
    -------
    dict
        :func:`run_acquire`'s record: ``rule`` ``"patterns"``, ``stopped`` ``"max-images"``,
        ``rows`` and ``cols`` 0, ``images`` what the capture took, no iterations.
    """
    from ..core.metrics import model_partial_error, model_relative_error
    from ..io.models import save_model
    from .pattern_capture import capture_patterns_estimated

    require(int(max_images) >= 2, f"max-images must be >= 2, got {max_images}")
    rig = opened.rig
    sym = opened.symmetric if symmetric is None else bool(symmetric)
    truth_matrix, partial = _truth_of(opened, truth)
    if progress is not None:
        progress(f"capturing {max_images} images under {method} patterns")
    model = capture_patterns_estimated(rig, method, int(max_images), symmetric=sym, seed=seed)
    images = max_images if model.images is None else model.images
    estimated = model.estimated_error
    provenance = {"rig": opened.spec, "rig_description": opened.description, "seed": int(seed), "rule": "patterns",
                  "stopped": "max-images", "method": method, "max_images": int(max_images), "images": images,
                  "symmetric": sym, "truncation": model.truncation}
    if progress is not None:
        progress(f"took {images} images; writing {out}")
    save_model(out, model, history=[], provenance=provenance, force=force)
    error, partial_error = None, None
    if partial is not None:
        partial_error = model_partial_error(model, partial)
        error = partial_error["relative_error"]
    elif truth_matrix is not None:
        error = model_relative_error(model, truth_matrix())
    return {"rig": opened.spec, "iterations": [], "rule": "patterns", "stopped": "max-images", "method": method,
            "estimated_error": None if estimated is None or not np.isfinite(estimated) else float(estimated),
            "rows": 0, "cols": 0, "images": images, "gamma": float(model.gamma), "model": str(out),
            "relative_error": error, "bound": model.bound, "clipped_entries": model.clipped_entries,
            **({"relative_error_interval": partial_error["relative_error_interval"], "partial_truth": partial_error}
               if partial_error is not None else {})}
