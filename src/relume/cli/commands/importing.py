"""``relume import``: an RTI light file (``.lp``) or a photometric-stereo folder, as a relume dataset."""

from __future__ import annotations

from typing import Optional

import typer

from ...errors import InputError
from . import FORCE_HELP


def register(app: typer.Typer) -> None:
    @app.command("import")
    def import_command(
        source: str = typer.Argument(..., help="A light file (FILE.lp), a folder holding one, or a photometric-stereo folder (filenames.txt, light_directions.txt)."),
        out: str = typer.Option(..., "-o", "--out", help="The dataset to write (.zarr or .npz), exactly at this path."),
        gamma: Optional[float] = typer.Option(None, "--gamma", help="Decode 8-bit images as value^G instead of sRGB."),
        linear: bool = typer.Option(False, "--linear", help="Take 8-bit images as linear (no decoding)."),
        size: Optional[str] = typer.Option(None, "--size", help="WxH: downsample every image to this size (area average)."),
        scale: Optional[float] = typer.Option(None, "--scale", help="F in (0, 1]: downsample by this factor (area average)."),
        angles: bool = typer.Option(False, "--angles", help="The light file's lines are IMAGE AZIMUTH ELEVATION in degrees."),
        normalize: bool = typer.Option(False, "--normalize", help="Divide each direction by its length instead of requiring unit vectors (within 1e-3)."),
        as_json: bool = typer.Option(False, "--json", help="Print the dataset's description as JSON on stdout."),
        force: bool = typer.Option(False, "--force", help=FORCE_HELP),
    ):
        """Read a capture made one light at a time (RTI dome, handheld RTI, photometric stereo) into a dataset of light directions."""
        from ..output import fail, print_json
        from ...io.captures import encoding_from, import_capture
        from ...io.claims import claims
        from ...sizes import parse_size

        try:
            with claims():
                wh = parse_size(size, "--size", example="512x384") if size is not None else None
                record = import_capture(source, out, encoding=encoding_from(gamma, linear), size=wh, scale=scale,
                                        angles=angles, normalize=normalize, force=force,
                                        progress=lambda line: typer.echo(line, err=True))
        except InputError as exc:
            fail(str(exc))
        if as_json:
            print_json(record)
            return
        W, H = record["size"]
        imp = record["import"]
        decoded = f" (8-bit decoded as {imp['gamma']})" if 8 in imp["bits"] else ""
        typer.echo(f"{out}: {record['images']} lights (directions), {W}x{H} px, from {imp['format']} {imp['path']}{decoded}"
                   + ("; mask kept" if imp["mask"] else ""))
