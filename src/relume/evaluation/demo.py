"""``make demo``: the paper's workflow on the virtual rig (section 4, Figure 3), validated by test lights.

1. **Acquire** on the virtual rig itself (:class:`~relume.capture.rigs.mitsuba.MitsubaRig`,
   ``shadow`` at 128x96 px under 64x64 lights): the loop of Figure 3 asks for batches of columns
   (images under one dot) and rows (reciprocal renders, the dual camera over the diffuser), which
   are rendered as it asks, until ``e_r / min(r, c) < ε`` or the sample budget.
2. **Fit** the kernel Nyström model (:func:`relume.core.method.kernel_nystrom`) and write it
   (``demo/model.zarr``).
3. **Validate** against a partial truth: K random test lights rendered on their own
   (:func:`relume.scenes.ground_truth.render_partial_truth`, cached under ``data/``), eq 15 over
   their columns with a bootstrap 95 % interval (:func:`relume.core.metrics.model_partial_error`);
   the same for interpolating the same column images over the light plane
   (:func:`relume.evaluation.baselines.interpolate_lights`), and for interpolating as many column
   images as the capture used images (rows + columns: the equal-image comparison, the extra
   columns at the next lights of the same Sobol sequence, :func:`equal_image_columns`).
4. **Relight** and write PNGs: a test light (truth | relit | error x4) and a spread of lights; the
   brute-force cost (one render per light at the measured seconds per column); the model exported
   for the web viewer (:func:`relume.viewer.export_web`).

Every output goes through :mod:`relume.io.atomic` (a second run replaces the demo's own outputs, and
refuses anything else at those paths). The pieces are functions of a :class:`DemoSettings`, so the
tests run them at a tiny size.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..core.method import kernel_nystrom
from ..core.metrics import model_partial_error, partial_relative_error
from ..errors import require


@dataclass(frozen=True)
class DemoSettings:
    """What the demo renders and how long it may capture.

    ``spp`` 32 keeps a 128x96 column under a quarter second on 2 cores; ``max_samples`` 150 is the
    paper's capture (150 rows and 150 columns); ``test_lights`` 100 gives an interval about ±10 %
    of the error wide on ``shadow`` (docs/validation.md, "Partial truth").
    """

    scene: str = "shadow"
    size: tuple[int, int] = (128, 96)  # W x H pixels
    lights: tuple[int, int] = (64, 64)  # Lx x Ly
    spp: int = 32
    batch: int = 10
    eps: float = 0.05
    max_samples: int = 150
    test_lights: int = 100
    seed: int = 0
    gamma: object = "auto"
    cache_dir: str = "data"


DEFAULT = DemoSettings()


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


class TimedRig:
    """A rig wrapper that adds up seconds and counts of ``columns`` and ``rows`` separately."""

    def __init__(self, rig):
        self.rig = rig
        self.image_shape = tuple(rig.image_shape)
        self.light_shape = tuple(rig.light_shape)
        self.seconds = {"columns": 0.0, "rows": 0.0}
        self.count = {"columns": 0, "rows": 0}

    def _timed(self, what: str, fn, idx):
        t0 = time.perf_counter()
        out = fn(idx)
        self.seconds[what] += time.perf_counter() - t0
        self.count[what] += len(out)
        return out

    def columns(self, lights):
        return self._timed("columns", self.rig.columns, lights)

    def rows(self, pixels):
        return self._timed("rows", self.rig.rows, pixels)

    def per(self, what: str) -> float:
        """Mean seconds per render of ``what`` (``nan`` before any)."""
        return self.seconds[what] / self.count[what] if self.count[what] else float("nan")


def validation_set_path(s: DemoSettings) -> Path:
    W, H = s.size
    Lx, Ly = s.lights
    return Path(s.cache_dir) / f"demo-test-{s.scene}-{W}x{H}-{Lx}x{Ly}-spp{s.spp}-seed{s.seed}-K{s.test_lights}.npz"


def validation_set(s: DemoSettings):
    """The partial truth of ``s`` (K test lights), rendered once and cached; returns it and the seconds spent."""
    from ..io.datasets import is_partial_truth, load_partial_truth
    from ..scenes.ground_truth import RenderJob, progress_bar, render_partial_truth

    job = RenderJob(s.scene, tuple(s.size), tuple(s.lights), s.spp, s.seed)
    path = validation_set_path(s)
    if path.exists() and is_partial_truth(path):
        pt = load_partial_truth(path)
        desc = json.loads(pt.description or "{}")
        if desc.get("render") == job.key() and len(pt.lights) == s.test_lights:
            _log(f"test set: {path} (cached)")
            return pt, 0.0
    path.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    update, stop = progress_bar(f"test lights {s.scene}")
    try:
        render_partial_truth(path, job, test_lights=s.test_lights, progress=update)
    finally:
        stop()
    seconds = time.perf_counter() - t0
    _log(f"test set: {path}, {s.test_lights} columns rendered in {seconds:.1f} s")
    return load_partial_truth(path), seconds


def capture(s: DemoSettings, progress=_log):
    """Run Figure 3's loop on the virtual rig; returns the aligned samples, the loop's result and the timed rig."""
    from ..capture.paper_loop import acquire
    from ..capture.rigs.mitsuba import MitsubaRig

    rig = TimedRig(MitsubaRig(s.scene, size=tuple(s.size), lights=tuple(s.lights), spp=s.spp, seed=s.seed))

    def line(it, state):
        progress(f"iteration {it.iteration}: r={it.rows} c={it.cols} e_r/min(r,c)={it.ratio:.4f} (eps {s.eps:g}) "
                 f"{it.seconds:.1f} s ({it.capture_seconds:.1f} s rendering)")

    result = acquire(rig, batch_rows=s.batch, batch_cols=s.batch, eps=s.eps, max_samples=s.max_samples, seed=s.seed,
                     light_positions=rig.rig.renderer.plane.positions(), on_iteration=line, fit_model=False)
    return result, rig


def interpolation_error(samples, partial, light_positions, *, columns=None, lights=None, **kw) -> dict:
    """Eq 15 (with its interval) of interpolating column images over the light plane, at the test lights.

    Parameters
    ----------
    samples : Samples
        The capture; its columns are interpolated unless ``columns`` and ``lights`` are given.
    partial : PartialTruth
    light_positions : ndarray of shape light_shape + (d,)
    columns : ndarray of shape (m, c'), optional
        Other column images to interpolate (e.g. as many as the capture's rows + columns).
    lights : array of int, shape (c',), optional
        Their lights.

    Notes
    -----
    Measured over the same entries as the model's (the capture's sampled rows and lights left out),
    so the two compare.
    """
    from .baselines import interpolate_lights, light_coordinates

    columns = samples.columns if columns is None else columns
    lights = np.asarray(samples.lights if lights is None else lights)
    coords = light_coordinates(tuple(partial.light_shape), light_positions)
    targets = np.asarray(partial.lights)
    est = interpolate_lights(columns, lights, targets, coords)
    measured = np.isin(targets, lights)
    if measured.any():  # a test light that was captured is measured (and left out of eq 15)
        where = np.searchsorted(lights, targets[measured], sorter=np.argsort(lights))
        est[:, measured] = columns[:, np.argsort(lights)[where]]
    return partial_relative_error(partial.column_matrix(), est, partial.lights, n_channels=samples.image_shape[2],
                                  sampled_pixels=samples.pixels, sampled_lights=samples.lights, **kw)


def equal_image_columns(rig, samples, partial, light_positions, *, seed: int) -> dict:
    """As many column images as the capture used images (rows + columns): the capture's columns and
    one more per row, at the next lights of the same Sobol sequence (test lights skipped, so the
    comparison stays on held-out lights); rendered here, outside the capture's count.

    Returns
    -------
    dict
        ``columns`` (m, r + c) float32, ``lights`` (r + c,) int64, ``seconds`` spent rendering.
    """
    from ..capture.sampling import next_lights

    extra = next_lights(tuple(samples.light_shape), len(samples.pixels), seed=seed, light_positions=light_positions,
                        taken=np.union1d(samples.lights, partial.lights))
    t0 = time.perf_counter()
    images = np.asarray(rig.columns(extra), dtype=np.float32)
    seconds = time.perf_counter() - t0
    new = images.reshape(len(extra), -1).T
    return {"columns": np.ascontiguousarray(np.hstack([samples.columns, new])),
            "lights": np.concatenate([np.asarray(samples.lights, np.int64), extra.astype(np.int64)]),
            "seconds": seconds}


def relit_figures(model, partial, out: Path, *, force: bool = False) -> list[str]:
    """PNGs: the unsampled test light nearest the grid's centre (truth | relit | error x4), and
    every 7th light at once (relit only).

    Returns
    -------
    paths : list of str
    light : int
        The test light relit.
    seconds : float
        Of the one-light relight (after a first one, which also makes the model's factors).
    """
    from ..scenes.preview import side_by_side, write_png

    H, W, C = model.image_shape
    n = model.n
    unsampled = np.flatnonzero(~np.isin(partial.lights, model.lights))
    require(unsampled.size >= 1, "the test set must hold a light the capture did not sample")
    Ly, Lx = model.light_shape
    centre = (Ly // 2) * Lx + Lx // 2
    k = int(unsampled[np.argmin(np.abs(partial.lights[unsampled] - centre))])
    light = np.asarray([partial.lights[k]])
    model.block(0, 0, light)  # the first product also makes the model's rank-k factors, once
    t0 = time.perf_counter()
    relit = model.block(0, model.m, light)[:, 0].reshape(H, W, C)  # one light: its column only, (m x k)(k x 1)
    seconds = time.perf_counter() - t0
    truth = partial.columns[..., k]
    relit = np.maximum(relit, 0)
    white = float(np.percentile(truth, 99.5)) or 1.0
    paths = [out / "relit_test_light.png", out / "relit_spread_lights.png"]
    write_png(paths[0], side_by_side([truth, relit, np.abs(relit - truth) * 4], whites=[white] * 3), scale=4, force=force)
    S = np.zeros((1, n), np.float32)
    S[0, ::7] = 1.0
    spread = np.maximum(model.relight_flat(S.T).reshape(H, W, C), 0)
    write_png(paths[1], side_by_side([spread]), scale=4, force=force)
    return [str(p) for p in paths], int(partial.lights[k]), seconds


def export_viewer(model_path: Path, out: Path, *, force: bool = False) -> str:
    """Export the model for the web viewer (:func:`relume.viewer.export_web`); the path of its ``index.html``."""
    from ..viewer import export_web

    return str(export_web(str(model_path), str(out), force=force))


def run_demo(out: str = "demo", settings: DemoSettings = DEFAULT, *, force: bool = False) -> dict:
    """Acquire on the virtual rig, fit, validate against test lights, relight; print the summary.

    Parameters
    ----------
    out : str
        Folder of the outputs: ``model.zarr``, ``relit_test_light.png``, ``relit_spread_lights.png``,
        and ``viewer/``.
    settings : DemoSettings
    force : bool, keyword-only
        Replace outputs that are not relume's.

    Returns
    -------
    dict
        The summary (printed by :func:`print_summary`): images, seconds per stage, eq 15 and its interval
        for the model and for interpolation, the brute-force cost.
    """
    from ..io.atomic import check_output
    from ..io.models import save_model

    s = settings
    outdir = Path(out)
    model_path = outdir / "model.zarr"
    outdir.mkdir(parents=True, exist_ok=True)
    check_output(model_path, "model", force=force)  # before any work: refuses what relume did not write
    W, H = s.size
    Lx, Ly = s.lights
    n = Lx * Ly
    t_start = time.perf_counter()
    partial, test_seconds = validation_set(s)
    _log(f"acquiring {s.scene} on the virtual rig: {W}x{H} px, {Lx}x{Ly} lights, {s.spp} spp")
    result, rig = capture(s)
    samples = result.samples
    t0 = time.perf_counter()
    model = kernel_nystrom(samples, gamma=s.gamma, seed=s.seed)
    fit_seconds = time.perf_counter() - t0
    save_model(model_path, model, history=[it.record() for it in result.history],
               provenance={"rig": f"scene:{s.scene},lights={Lx}x{Ly},size={W}x{H},spp={s.spp}", "demo": asdict(s),
                           "method": "kernel-nystrom", "stopped": result.stopped}, force=force)
    kn = model_partial_error(model, partial, seed=s.seed)
    positions = rig.rig.renderer.plane.positions()
    interp = interpolation_error(samples, partial, positions, seed=s.seed)
    equal = equal_image_columns(rig.rig, samples, partial, positions, seed=s.seed)
    interp_equal = interpolation_error(samples, partial, positions, columns=equal["columns"], lights=equal["lights"],
                                       seed=s.seed)
    interp_equal["seconds_rendering"] = equal["seconds"]
    figures, relit_light, relight_seconds = relit_figures(model, partial, outdir, force=force)
    per_column = rig.per("columns")
    images = rig.count["columns"] + rig.count["rows"]
    summary = {
        "scene": s.scene, "size": [W, H], "lights": [Lx, Ly], "spp": s.spp, "stopped": result.stopped,
        "rows": int(len(samples.pixels)), "columns": int(len(samples.lights)), "images": int(images),
        "gamma": float(model.gamma),
        "seconds": {"columns": rig.seconds["columns"], "rows": rig.seconds["rows"], "fit": fit_seconds,
                    "relight_one_light": relight_seconds, "validation_set": test_seconds},
        "seconds_per_column": per_column, "seconds_per_row": rig.per("rows"),
        "kernel_nystrom": kn, "interpolation": interp, "interpolation_equal_images": interp_equal,
        "brute_force": {"renders": n, "seconds": n * per_column},
        "relit_test_light": relit_light, "figures": figures, "model": str(model_path),
    }
    viewer = export_viewer(model_path, outdir / "viewer", force=force)
    summary["viewer"] = viewer
    summary["seconds"]["total"] = time.perf_counter() - t_start
    print_summary(summary)
    return summary


def print_summary(summary: dict) -> None:
    """The demo's result on stdout: images, time, error with interval, interpolation, brute force."""
    s, kn, ip = summary["seconds"], summary["kernel_nystrom"], summary["interpolation"]
    W, H = summary["size"]
    Lx, Ly = summary["lights"]
    lo, hi = kn["relative_error_interval"]
    ilo, ihi = ip["relative_error_interval"]
    bf = summary["brute_force"]
    print(f"{summary['scene']}: {W}x{H} px, {Lx}x{Ly} = {Lx * Ly} lights, {summary['spp']} spp, rendered as the loop asked")
    print(f"images used: {summary['images']} ({summary['rows']} rows + {summary['columns']} columns; stopped: {summary['stopped']})")
    print(f"time: columns {s['columns']:.1f} s ({summary['seconds_per_column']:.3f} s each), rows {s['rows']:.1f} s "
          f"({summary['seconds_per_row']:.3f} s each), fit {s['fit']:.1f} s (gamma {summary['gamma']:.3g}), "
          f"relight of one light {s['relight_one_light']:.2f} s; total {s['total']:.0f} s")
    print(f"eq 15 against {kn['test_lights']} test lights: kernel Nystrom {kn['relative_error']:.4f} "
          f"(95 % interval {lo:.4f}-{hi:.4f})")
    print(f"interpolation of the same {summary['columns']} column images: {ip['relative_error']:.4f} "
          f"(95 % interval {ilo:.4f}-{ihi:.4f})")
    eq = summary.get("interpolation_equal_images")
    if eq:
        elo, ehi = eq["relative_error_interval"]
        print(f"interpolation of {summary['images']} column images (as many images as kernel Nystrom used): "
              f"{eq['relative_error']:.4f} (95 % interval {elo:.4f}-{ehi:.4f})")
    print(f"brute force: {bf['renders']} renders x {summary['seconds_per_column']:.3f} s = {bf['seconds'] / 60:.1f} min")
    for f in summary["figures"]:
        print(f"wrote {f}")
    print(f"viewer: {summary['viewer']} (static folder); interactive: relume view {summary['model']}")


__all__ = ["DemoSettings", "DEFAULT", "TimedRig", "capture", "validation_set", "interpolation_error", "equal_image_columns",
           "relit_figures",
           "run_demo", "print_summary"]
