"""``relume scene``: the virtual rig's scenes, built-in or a Mitsuba 3 scene file (list, preview, render ground truth)."""

from __future__ import annotations

from typing import Optional

import typer

from ...errors import InputError
from . import FORCE_HELP

SCENE_HELP = "A built-in scene (relume scene list) or a Mitsuba 3 scene file (.xml)."
PLANE_HELP = ("Scene files: where the light plane goes, auto or CENTER;NORMAL;UP;WxH (scene units, vectors x,y,z; "
              "docs/virtual-rig.md).")
KEEP_HELP = "Scene files: keep the file's own emitters, as a constant ambient term (removed by default)."


def _scene_and_size(name: str, size: Optional[str], plane: Optional[str], keep_emitters: bool, default: str):
    """The scene's reference (a file's absolute path with its plane options) and the image size text
    (a scene file's film size when no --size is given)."""
    from ...scenes import SCENES
    from ...scenes.files import is_scene_file_reference, scene_file_spec, scene_reference

    if name in SCENES or not is_scene_file_reference(name):
        if plane is not None or keep_emitters:
            raise InputError(f"--plane and --keep-emitters must be used with a scene file (.xml), got scene {name!r}")
        return name, size or default
    ref = scene_reference(name, plane=plane or "auto", keep_emitters=keep_emitters)
    if size is None:
        W, H = scene_file_spec(ref).camera.film
        size = f"{W}x{H}"
    return ref, size


def register(app: typer.Typer) -> None:
    scene_app = typer.Typer(add_completion=False, no_args_is_help=False, pretty_exceptions_enable=False,
                            help="Built-in Mitsuba scenes of the virtual rig: list, preview, render ground truth.")

    @scene_app.command("list")
    def list_scenes():
        """Name, effect and estimator of every built-in scene."""
        from ...scenes import SCENES

        for spec in SCENES.values():
            typer.echo(f"{spec.name:<16} {spec.summary}")

    @scene_app.command()
    def preview(
        name: str = typer.Argument(..., help=SCENE_HELP),
        out: str = typer.Option(..., "-o", "--out", help="PNG to write: all lights on | the centre light (| a scene file's light plane and camera)."),
        lights: str = typer.Option("32x32", "--lights", help="Light grid LXxLY."),
        size: Optional[str] = typer.Option(None, "--size", help="Image WxH (default 256x192; a scene file: its film size)."),
        spp: int = typer.Option(64, "--spp", help="Samples per pixel."),
        seed: int = typer.Option(0, "--seed", help="Sampler seed."),
        plane: Optional[str] = typer.Option(None, "--plane", help=PLANE_HELP),
        keep_emitters: bool = typer.Option(False, "--keep-emitters", help=KEEP_HELP),
        force: bool = typer.Option(False, "--force", help=FORCE_HELP),
    ):
        """Render the scene under all lights at once and under the centre light, side by side; for a
        scene file also an overview with the light plane's outline and dots (and the camera) drawn in."""
        from ...io.atomic import check_output
        from ...io.claims import claims
        from ..output import fail
        from ...scenes import SceneRenderer
        from ...sizes import parse_size
        from ...scenes.preview import overview, side_by_side, write_png

        try:
            with claims():
                check_output(out, "image", force=force)
                name, size = _scene_and_size(name, size, plane, keep_emitters, "256x192")
                r = SceneRenderer(name, size=parse_size(size, "size"), lights=parse_size(lights, "lights"), spp=spp, seed=seed)
                everything, centre = r.preview()
                panels = side_by_side([everything, centre])
                overview_panel = r.spec.place_plane is not None  # a scene file: where the lights are, seen from beside the camera
                if overview_panel:
                    import numpy as np

                    gap = np.zeros((panels.shape[0], 2, 3), np.uint8)
                    panels = np.concatenate([panels, gap, overview(r, r.size, seed=seed)], axis=1)
                write_png(out, panels, force=force)
        except InputError as exc:
            fail(str(exc))
        what = " | the light plane (outline, dots) and the camera from beside it" if overview_panel else ""
        typer.echo(f"wrote {out}: {name} under all {r.n_lights} lights | under the centre light{what}", err=True)

    @scene_app.command()
    def render(
        name: str = typer.Argument(..., help=SCENE_HELP),
        out: str = typer.Option(..., "-o", "--out", help="Dataset to write: .npz, or a Zarr store (.zarr)."),
        lights: str = typer.Option("32x32", "--lights", help="Light grid LXxLY (marble: lights are the pixels)."),
        size: Optional[str] = typer.Option(None, "--size", help="Image WxH (default 64x48; a scene file: its film size)."),
        spp: int = typer.Option(64, "--spp", help="Samples per pixel of each column."),
        seed: int = typer.Option(0, "--seed", help="Sampler seed (the same for every column)."),
        independent_noise: bool = typer.Option(False, "--independent-noise", help="A different seed per column (camera-like noise)."),
        batch: int = typer.Option(1, "--batch", help="Rows of the light grid per batch (written, and resumable, batch by batch)."),
        dask: Optional[str] = typer.Option(None, "--dask", help="local, local:N or tcp://HOST:PORT: render batches on dask.distributed."),
        test_lights: Optional[int] = typer.Option(None, "--test-lights", help="Render only K random columns (a partial truth, docs/datasets.md)."),
        test_pixels: int = typer.Option(0, "--test-pixels", help="With --test-lights: also P random rows by reciprocity."),
        plane: Optional[str] = typer.Option(None, "--plane", help=PLANE_HELP),
        keep_emitters: bool = typer.Option(False, "--keep-emitters", help=KEEP_HELP),
        force: bool = typer.Option(False, "--force", help=FORCE_HELP),
    ):
        """Render every column into a dataset (ground truth); an interrupted render resumes.

        With --test-lights K [--test-pixels P]: only K random columns and P random rows, their
        indices beside them (a partial truth for acquire --truth, compare and evaluation)."""
        from pathlib import Path

        from ...io.atomic import check_output
        from ...io.claims import claims
        from ..output import fail
        from ...sizes import parse_size
        from ...scenes.ground_truth import RenderJob, progress_bar, render_ground_truth

        stop = None
        try:
            with claims():
                check_output(out, "dataset", force=force)  # before any rendering
                name, size = _scene_and_size(name, size, plane, keep_emitters, "64x48")
                if test_lights is not None or test_pixels:
                    from ...scenes.ground_truth import render_partial_truth

                    if test_lights is None:
                        raise InputError(f"--test-pixels needs --test-lights K (K >= 1), got --test-pixels {test_pixels} alone")
                    job = RenderJob(name, parse_size(size, "size"), parse_size(lights, "lights"), spp, seed, independent_noise)
                    update, stop = progress_bar(f"{name} (test set)")
                    report = render_partial_truth(out, job, test_lights=test_lights, test_pixels=test_pixels, dask=dask,
                                                  progress=update, force=force)
                    stop()
                    typer.echo(f"wrote {out}: partial truth, {test_lights} test lights and {test_pixels} test pixels", err=True)
                    return
                check_output(Path(out).with_name(Path(out).name + ".partial.zarr"), "partial", force=force,
                             what="the partial store of output")
                job = RenderJob(name, parse_size(size, "size"), parse_size(lights, "lights"), spp, seed, independent_noise)
                job.renderer()  # validate every argument before starting
                update, stop = progress_bar(f"{name}")
                report = render_ground_truth(out, job, batch_rows=batch, dask=dask, progress=update, force=force)
        except InputError as exc:
            if stop:
                stop(keep=False)
            fail(str(exc))
        except BaseException as exc:  # Ctrl-C (Dr.Jit may wrap it in its own error), or a bug
            if stop:
                stop(keep=False)
            from ..output import interrupted, is_interrupt

            if is_interrupt(exc):
                partial = Path(out).with_name(Path(out).name + ".partial.zarr")
                if partial.exists():  # removed again when no batch had finished
                    interrupted(f"the finished batches are kept in {partial}: run the same command again to resume")
                interrupted("no batch had finished; nothing was kept")
            raise
        stop()
        if report.cached:
            typer.echo(f"{out}: already rendered with these parameters ({report.columns} columns)", err=True)
        else:
            typer.echo(f"wrote {out}: {report.columns} columns ({report.rendered} rendered now)", err=True)

    app.add_typer(scene_app, name="scene")
