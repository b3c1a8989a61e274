"""Ground truth: every column of a scene into a dataset, resumable, locally or on dask.distributed.

Columns are rendered batch by batch (a batch = whole rows of the light grid) into a Zarr store
``OUT.partial.zarr`` beside the output, whose ``done`` array marks finished batches; an interrupted
render resumes there when run again with the same parameters. When every batch is done the store
replaces ``OUT`` (``.zarr``, :func:`relume.io.atomic.commit`: the old one stays whole until then) or is
converted to ``OUT`` (``.npz``, by :func:`relume.io.datasets.save_dataset`), so ``OUT`` never holds a
partial dataset. If ``OUT`` already holds a render with the same parameters nothing is rendered (a
cache for ``make ground-truth``). Both ``OUT`` and the partial store are checked before anything is
rendered (:func:`relume.io.atomic.check_output`): a path that is not relume's is refused unless ``force``.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..cluster import parse_dask_spec
from ..errors import InputError, require
from ..io.claims import releasing_claims
from ..io.checks import ZARR_WRITE_CONFIG
from .renderer import SceneRenderer

#: Version of the partial-store layout; a store of another version is rendered again.
FORMAT = 1


@dataclass(frozen=True)
class RenderJob:
    """Everything that determines a ground-truth render (and so its cache key)."""

    scene: str
    size: tuple[int, int]
    lights: tuple[int, int]
    spp: int
    seed: int
    independent_noise: bool = False

    def renderer(self) -> SceneRenderer:
        return SceneRenderer(self.scene, size=tuple(self.size), lights=tuple(self.lights), spp=self.spp, seed=self.seed,
                             independent_noise=self.independent_noise)

    def key(self) -> dict:
        from .library import get_scene, scene_version

        d = asdict(self)
        d["size"], d["lights"], d["format"] = list(self.size), list(self.lights), FORMAT
        d["scene_version"] = scene_version(get_scene(self.scene))
        return d


@dataclass(frozen=True)
class RenderReport:
    """What :func:`render_ground_truth` did."""

    path: str
    columns: int
    rendered: int
    cached: bool


def _key_of_existing(path: Path) -> dict | None:
    """The render key stored in an existing dataset, or None."""
    try:
        if path.suffix == ".zarr" or path.is_dir():
            import zarr

            return dict(zarr.open_group(str(path), mode="r").attrs.get("relume_render", {})) or None
        with np.load(path, allow_pickle=False) as z:
            desc = json.loads(str(z["description"])) if "description" in z.files else {}
        return desc.get("render")
    except Exception:  # a foreign or damaged file: not our cache
        return None


def _open_partial(path: Path, job: RenderJob, image_shape, light_shape):
    import zarr

    from ..io.atomic import publish

    key = job.key()
    if path.exists():
        try:
            g = zarr.open_group(str(path), mode="r+")
            if dict(g.attrs.get("relume_render", {})) == key and "T" in g and "done" in g:
                return g
        except Exception:
            pass
    with publish(path, "partial", force=True) as tmp:  # checked by render_ground_truth (check_output)
        _new_partial(zarr.open_group(str(tmp), mode="w"), key, image_shape, light_shape)
    return zarr.open_group(str(path), mode="r+")


def _new_partial(g, key: dict, image_shape, light_shape) -> None:
    """Create the arrays ``T`` and ``done`` of an empty partial store in group ``g``."""
    import zarr

    H, W, C = image_shape
    Ly, Lx = light_shape
    g.create_array("T", shape=(H, W, C, Ly, Lx), chunks=(H, W, C, 1, Lx), dtype="float32", fill_value=0.0, config=ZARR_WRITE_CONFIG,
                   compressors=zarr.codecs.BloscCodec(cname="zstd", clevel=3, shuffle="bitshuffle"))
    g.create_array("done", shape=(Ly,), chunks=(Ly,), dtype="uint8", fill_value=0)
    g.attrs.update({"relume_render": key, "relume_output": "partial"})


# --------------------------------------------------------------------- workers
_WORKER_RENDERERS: dict[str, SceneRenderer] = {}


def render_columns(job: RenderJob, lights) -> np.ndarray:
    """Columns ``lights`` of ``job``, ``(k, H, W, C)``; the renderer is kept per process."""
    r = _worker_renderer(job)
    return np.stack([r.column(int(j)) for j in lights])


def _worker_renderer(job: RenderJob) -> SceneRenderer:
    """This process's renderer of ``job`` (loaded once, the last job's dropped)."""
    key = json.dumps(job.key(), sort_keys=True)
    if key not in _WORKER_RENDERERS:
        _WORKER_RENDERERS.clear()
        _WORKER_RENDERERS[key] = job.renderer()
    return _WORKER_RENDERERS[key]


@releasing_claims
def render_ground_truth(out: str | os.PathLike, job: RenderJob, *, batch_rows: int = 1, dask: str | None = None,
                        progress: Callable[[int, int], None] | None = None, force: bool = False) -> RenderReport:
    """Render every column of ``job`` into the dataset ``out`` (``.zarr`` store or ``.npz``).

    Parameters
    ----------
    out : path
        Written exactly there, only once complete; the partial store is ``out + ".partial.zarr"``.
    job : RenderJob
    batch_rows : int, keyword-only
        Rows of the light grid per batch (``batch_rows · Lx`` columns per write).
    dask : str, optional, keyword-only
        ``local``, ``local:N`` or ``tcp://HOST:PORT``: render batches on a dask.distributed cluster.
    progress : callable (done, total), optional
        Called after each batch with columns done so far; raising from it stops the render
        (finished batches are kept).
    force : bool, keyword-only
        Replace ``out`` and the partial store even when they are not relume's
        (:func:`relume.io.atomic.check_output`); both are checked before anything is rendered.

    Returns
    -------
    RenderReport
    """
    from ..io.atomic import check_output
    from ..io.claims import release

    out = Path(out)
    require(batch_rows >= 1, f"batch must be >= 1, got {batch_rows}")
    if dask:
        parse_dask_spec(dask)  # a bad --dask is refused before anything is rendered
    renderer = job.renderer()  # validates the parameters before anything is touched
    image_shape, light_shape = renderer.image_shape, renderer.light_shape
    n = renderer.n_lights
    check_output(out, "dataset", force=force)
    partial = out.with_name(out.name + ".partial.zarr")
    check_output(partial, "partial", force=force, what="the partial store of output")
    if out.exists() and _key_of_existing(out) == job.key():
        release(partial)
        release(out)
        return RenderReport(str(out), n, 0, True)

    g = _open_partial(partial, job, image_shape, light_shape)
    Ly, Lx = light_shape
    done = np.asarray(g["done"][...]).astype(bool)
    todo = [ly for ly in range(Ly) if not done[ly]]
    batches = [todo[i : i + batch_rows] for i in range(0, len(todo), batch_rows)]
    count = int(done.sum()) * Lx
    rendered = 0

    def write(rows, cols):
        nonlocal count, rendered
        block = np.moveaxis(cols.reshape((len(rows), Lx) + image_shape), (0, 1), (3, 4))  # (H, W, C, k, Lx)
        for i, ly in enumerate(rows):
            g["T"].with_config(ZARR_WRITE_CONFIG)[:, :, :, ly : ly + 1, :] = block[:, :, :, i : i + 1, :]
            g["done"][ly] = 1
        count += len(rows) * Lx
        rendered += len(rows) * Lx
        if progress is not None:
            progress(count, n)

    def lights_of(rows):
        return [ly * Lx + lx for ly in rows for lx in range(Lx)]

    try:
        if progress is not None:
            progress(count, n)
        _render_batches(job, renderer, batches, write, lights_of, dask)
    except BaseException as exc:
        from ..io.atomic import discard, is_disk_error

        kept = done.any() or rendered > 0
        if not kept:  # nothing to resume from: no partial store left behind
            discard(partial)
        if is_disk_error(exc):  # the batches are written into the partial store, outside publish
            raise InputError(f"the partial store {str(partial)!r} of output {str(out)!r} must be writable, the write "
                             f"failed ({exc.strerror})" + ("; the finished batches are kept there: free space and "
                                                           "run the same command again to resume" if kept else "")) from None
        raise
    _finish(g, partial, out, renderer, job)
    release(partial)
    release(out)
    return RenderReport(str(out), n, rendered, False)


def _render_batches(job: RenderJob, renderer: SceneRenderer, batches, write, lights_of, dask: str | None) -> None:
    """Render every batch (rows of the light grid) and ``write`` it, locally or on dask.distributed."""
    if dask:
        from ..cluster import dask_client

        with dask_client(dask) as client:
            from distributed import as_completed

            futures = {client.submit(render_columns, job, lights_of(rows), pure=False): rows for rows in batches}
            for fut in as_completed(futures):
                write(futures[fut], fut.result())
    else:
        for rows in batches:
            write(rows, np.stack([renderer.column(j) for j in lights_of(rows)]))


def _finish(g, partial: Path, out: Path, renderer: SceneRenderer, job: RenderJob) -> None:
    from ..io.atomic import commit, discard
    from ..io.datasets import save_dataset

    desc = renderer.description()
    desc["render"] = job.key()
    positions = _light_positions(renderer)
    if out.suffix == ".zarr":
        g.create_array("light_positions", data=positions, overwrite=True, config=ZARR_WRITE_CONFIG)
        g.attrs["description"] = json.dumps(desc)
        commit(partial, out, "dataset")  # under render_ground_truth's claim of out (check_output)
    else:
        save_dataset(out, np.asarray(g["T"][...]), light_positions=positions, description=json.dumps(desc))
        discard(partial)  # under render_ground_truth's claim of the partial store


def _light_positions(renderer: SceneRenderer) -> np.ndarray:
    """Dot centres on the plane, or (marble) the surface points the pixels see."""
    if renderer.plane is not None:
        return renderer.plane.positions()
    return renderer.surface_points()


def progress_bar(label: str):
    """A rich progress bar on stderr as a ``progress(done, total)`` callable, and its closer."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    bar = Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                   console=Console(stderr=True), transient=False)
    task = None

    def update(done: int, total: int) -> None:
        nonlocal task
        if task is None:
            bar.start()
            task = bar.add_task(label, total=total)
        bar.update(task, completed=done)

    def close(keep: bool = True) -> None:
        """Stop the bar: nothing if it never started; ``keep=False`` (an error) erases it, so that
        the error's line is the only one."""
        if task is None:
            return
        if not keep:
            bar.live.transient = True
        bar.stop()

    return update, close


# --------------------------------------------------------------------- partial truth

#: Added to the render seed to seed the draw of test lights and pixels, so that the test set is
#: not the sampler's stream (any fixed offset would do).
TEST_DRAW_OFFSET = 1_000_003


def draw_test_set(n_lights: int, n_pixels: int, test_lights: int, test_pixels: int = 0, *, seed: int = 0):
    """K random lights and P random pixels (uniform, without replacement), each sorted.

    Returns
    -------
    lights : ndarray of shape (K,), int64
    pixels : ndarray of shape (P,), int64
    """
    require(isinstance(test_lights, (int, np.integer)) and 1 <= test_lights <= n_lights,
            f"--test-lights must be an integer in [1, {n_lights}] (the lights), got {test_lights!r}")
    require(isinstance(test_pixels, (int, np.integer)) and 0 <= test_pixels <= n_pixels,
            f"--test-pixels must be an integer in [0, {n_pixels}] (the pixels), got {test_pixels!r}")
    rng = np.random.default_rng(int(seed) + TEST_DRAW_OFFSET)
    lights = np.sort(rng.choice(n_lights, size=int(test_lights), replace=False)).astype(np.int64)
    pixels = np.sort(rng.choice(n_pixels, size=int(test_pixels), replace=False)).astype(np.int64)
    return lights, pixels


def render_rows(job: RenderJob, pixels) -> np.ndarray:
    """Rows ``pixels`` of ``job`` by reciprocity, ``(k, C) + light_shape``; the renderer is kept per process."""
    r = _worker_renderer(job)
    return np.stack([r.row(int(p)) for p in pixels])


@releasing_claims
def render_partial_truth(out: str | os.PathLike, job: RenderJob, *, test_lights: int, test_pixels: int = 0,
                         batch: int = 16, dask: str | None = None, progress: Callable[[int, int], None] | None = None,
                         force: bool = False) -> RenderReport:
    """Render K random columns (and P random rows) of ``job`` as a partial truth at ``out``.

    The test lights and pixels are drawn uniformly without replacement (:func:`draw_test_set`,
    seeded by ``job.seed``) and stored beside their columns and rows
    (:func:`relume.io.datasets.save_partial_truth`, docs/datasets.md). ``out`` is checked before
    anything is rendered and written only when complete; rows use the renderer's reciprocal setup.

    Parameters
    ----------
    out : path
        ``.npz`` or ``.zarr``.
    job : RenderJob
    test_lights, test_pixels : int, keyword-only
        K >= 1 columns and P >= 0 rows.
    batch : int, keyword-only
        Columns (or rows) per task on Dask, and per progress step.
    dask : str, optional, keyword-only
        ``local``, ``local:N`` or ``tcp://HOST:PORT``.
    progress : callable (done, total), optional
    force : bool, keyword-only

    Returns
    -------
    RenderReport
        ``columns`` is K + P (renders), ``rendered`` the same.
    """
    from ..io.atomic import check_output
    from ..io.claims import release
    from ..io.datasets import PartialTruth, save_partial_truth

    require(isinstance(batch, (int, np.integer)) and batch >= 1, f"batch must be >= 1, got {batch}")
    if dask:
        parse_dask_spec(dask)
    renderer = job.renderer()
    H, W, C = renderer.image_shape
    require(not renderer.spec.symmetric or test_pixels == 0,
            f"--test-pixels must be 0 for the symmetric scene {job.scene!r} (its rows are its columns), got {test_pixels}")
    lights, pixels = draw_test_set(renderer.n_lights, H * W, test_lights, test_pixels, seed=job.seed)
    check_output(out, "dataset", force=force)
    total = lights.size + pixels.size
    done = 0

    def step(k: int) -> None:
        nonlocal done
        done += k
        if progress is not None:
            progress(done, total)

    if progress is not None:
        progress(0, total)
    col_batches = [lights[i : i + batch] for i in range(0, lights.size, batch)]
    row_batches = [pixels[i : i + batch] for i in range(0, pixels.size, batch)]
    cols: dict[int, np.ndarray] = {}
    rows: dict[int, np.ndarray] = {}
    if dask:
        from ..cluster import dask_client

        with dask_client(dask) as client:
            from distributed import as_completed

            futures = {client.submit(render_columns, job, b.tolist(), pure=False): ("c", k) for k, b in enumerate(col_batches)}
            futures.update({client.submit(render_rows, job, b.tolist(), pure=False): ("r", k) for k, b in enumerate(row_batches)})
            for fut in as_completed(futures):
                kind, k = futures[fut]
                (cols if kind == "c" else rows)[k] = fut.result()
                step(len(col_batches[k] if kind == "c" else row_batches[k]))
    else:
        for k, b in enumerate(col_batches):
            cols[k] = np.stack([renderer.column(int(j)) for j in b])
            step(len(b))
        for k, b in enumerate(row_batches):
            rows[k] = np.stack([renderer.row(int(p)) for p in b])
            step(len(b))
    columns = np.moveaxis(np.concatenate([cols[k] for k in range(len(col_batches))]), 0, -1)  # (H, W, C, K)
    row_arr = (np.concatenate([rows[k] for k in range(len(row_batches))]) if row_batches
               else np.zeros((0, C) + tuple(renderer.light_shape), np.float32))
    desc = renderer.description()
    desc["render"] = job.key()
    desc["partial"] = {"test_lights": int(lights.size), "test_pixels": int(pixels.size),
                       "draw": "uniform without replacement", "draw_seed": int(job.seed) + TEST_DRAW_OFFSET}
    positions = _light_positions(renderer)
    save_partial_truth(out, PartialTruth(columns, lights, row_arr, pixels, tuple(renderer.light_shape), positions,
                                         json.dumps(desc)), force=force)
    release(out)
    return RenderReport(str(out), total, total, False)


__all__ = ["RenderJob", "RenderReport", "render_ground_truth", "render_columns", "render_rows", "render_partial_truth",
           "draw_test_set", "progress_bar"]
