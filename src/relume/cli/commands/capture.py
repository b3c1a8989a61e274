"""``relume capture init/plan/ingest/status/finish``: capture sessions for a physical rig (section 4)."""

from __future__ import annotations

from typing import Optional

import typer

from ...errors import InputError
from . import FORCE_HELP


def register(app: typer.Typer) -> None:
    capture_app = typer.Typer(no_args_is_help=False, help="Capture sessions for a physical projector-camera rig (section 4).")
    app.add_typer(capture_app, name="capture")

    def _fail(exc: InputError) -> None:
        from ..output import fail

        fail(str(exc))

    @capture_app.command("init")
    def init(
        folder: str = typer.Argument(..., help="The session folder to create."),
        image: str = typer.Option(..., "--image", help="The model's image size WxH (camera images may be larger)."),
        lights: str = typer.Option(..., "--lights", help="The light grid LXxLY on the diffuser."),
        calibration: Optional[str] = typer.Option(None, "--calibration", help="Calibration .npz: light gains on a coarse grid, dual-camera homography, responses."),
        batch: int = typer.Option(10, "--batch", help="Lights and pixels per batch."),
        eps: float = typer.Option(0.05, "--eps", help="Stop when e_r / min(r, c) < eps."),
        seed: int = typer.Option(0, "--seed", help="Seeds the light sequence and k-means."),
        max_samples: Optional[int] = typer.Option(None, "--max-samples", help="Stop once r or c reaches N."),
        projector: str = typer.Option("1024x768", "--projector", help="Projector resolution WxH for the pattern images."),
        patterns: Optional[str] = typer.Option(None, "--patterns", help="Capture under light patterns instead: hadamard or compressive (one step of --images patterns), arnoldi (one step per pattern, the dual setup), or auto (relume's default: a first step measures whether multiplexing pays, then arnoldi, hadamard or the loop's columns and rows)."),
        images: Optional[int] = typer.Option(None, "--images", help="With --patterns: every image the session takes (the probes of the estimate included)."),
        force: bool = typer.Option(False, "--force", help=FORCE_HELP),
    ):
        """Create a capture session (the adaptive loop's columns and rows, or one step of light patterns)."""
        from ...io.claims import claims
        from ...capture.rigs.session import init_session
        from ...sizes import parse_size

        try:
            with claims():
                s = init_session(folder, image=parse_size(image, "--image", example="64x48"), lights=parse_size(lights, "--lights", example="64x48"),
                                 calibration=calibration, batch=batch, eps=eps, seed=seed, max_samples=max_samples,
                                 projector=parse_size(projector, "--projector", example="64x48"),
                                 patterns=patterns, images=images, force=force)
        except InputError as exc:
            _fail(exc)
        typer.echo(f"session {s.path}: image {image}, lights {lights}; next: relume capture plan {folder}", err=True)

    @capture_app.command("plan")
    def plan_cmd(folder: str = typer.Argument(..., help="The session folder.")):
        """Write the next batch to capture (lights with patterns, or pixels for the lasers); prints its folder."""
        from ...capture.rigs.session import Session
        from ...capture.rigs.session_steps import plan

        try:
            step, where = plan(Session(folder))
        except InputError as exc:
            _fail(exc)
        if where is None:
            typer.echo(f"nothing to capture: the loop stopped ({step.reason}); run relume capture finish {folder} -o MODEL", err=True)
            return
        typer.echo(f"batch {step.batch} {step.kind}: capture into {where} (see batch.json), then relume capture ingest {folder} {where}", err=True)
        typer.echo(str(where))

    @capture_app.command("ingest")
    def ingest_cmd(
        folder: str = typer.Argument(..., help="The session folder."),
        batch: str = typer.Argument(..., help="The batch folder written by plan, holding the captured images."),
        as_json: bool = typer.Option(False, "--json", help="Print what was ingested as JSON."),
    ):
        """Read a captured batch into the session (atomic; a batch already in changes nothing)."""
        from ..output import print_json
        from ...capture.rigs.session import Session
        from ...capture.rigs.session_steps import ingest

        try:
            result = ingest(Session(folder), batch)
        except InputError as exc:
            _fail(exc)
        if as_json:
            print_json(result)
            return
        it = result["iteration"]
        msg = f"batch {result['batch']} {result['kind']}: " + ("ingested" if result["ingested"] else "already in, nothing changed")
        if it:
            msg += f"; r={it['rows']} c={it['cols']} e_r/min(r,c)={it['ratio']:.4f}"
        typer.echo(msg, err=True)

    @capture_app.command("status")
    def status_cmd(
        folder: str = typer.Argument(..., help="The session folder."),
        as_json: bool = typer.Option(False, "--json", help="Print the status as JSON."),
    ):
        """Where the loop stands against eps."""
        from ..output import print_json
        from ...capture.rigs.session import Session, status

        try:
            st = status(Session(folder))
        except InputError as exc:
            _fail(exc)
        if as_json:
            print_json(st)
            return
        for it in st["iterations"]:
            typer.echo(f"iteration {it['iteration']}: r={it['rows']} c={it['cols']} gamma={it['gamma']:.4g} "
                       f"e_r={it['rank_factor']:.4g} e_r/min(r,c)={it['ratio']:.4f} (eps {st['eps']:g}) rank f(A)={it['rank_fA']}")
        check = st.get("multiplexing")
        if check is not None:
            then = {"arnoldi": "optical Arnoldi's patterns", "hadamard": "Hadamard patterns"}.get(
                (st.get("patterns") or {}).get("method"), "columns and rows")
            typer.echo(f"multiplexing check: noise {check['bright_noise']:.3g} under half the lights, "
                       f"{check['dim_noise']:.3g} under one or two; gain {check['gain']:.3g}: the session captures "
                       f"under {then} (the check took {st['check_images']} images)")
        if "patterns" in st:
            own = st["images"] - st.get("check_images", 0)
            typer.echo(f"{st['patterns']['method']}: {own} of {st['patterns']['images']} images captured")
        nxt = st["next"]
        typer.echo(f"next: {'done (' + nxt['stopped'] + ')' if nxt['kind'] == 'done' else 'batch ' + str(nxt['batch']) + ' ' + nxt['kind']}")

    @capture_app.command("finish")
    def finish_cmd(
        folder: str = typer.Argument(..., help="The session folder."),
        out: str = typer.Option(..., "-o", "--out", help="The model store to write (exactly at this path)."),
        gamma: str = typer.Option("auto", "--gamma", help="The model's kernel: auto, paper or a number."),
        as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
        force: bool = typer.Option(False, "--force", help=FORCE_HELP),
    ):
        """Reconstruct the model from every complete batch."""
        from ...io.claims import claims
        from ..output import print_json
        from ...core.method import parse_gamma
        from ...capture.rigs.session import Session
        from ...capture.rigs.session_steps import finish

        try:
            with claims():
                result = finish(Session(folder), out, gamma=parse_gamma(gamma), force=force)
        except InputError as exc:
            _fail(exc)
        if as_json:
            print_json(result)
            return
        if "method" in result:  # a pattern session
            est = result["estimated_error"]
            typer.echo(f"wrote {out}: {result['method']} from {result['images']} images"
                       + (f", estimated error {est:.4g}" if est is not None else ""), err=True)
            return
        typer.echo(f"wrote {out}: r={result['rows']} c={result['cols']} gamma={result['gamma']:.4g}", err=True)
