"""``relume acquire``: capture on any rig until the held-out estimate reaches a target (default), or
by the paper's adaptive rule of Figure 3 (``--eps``), written as a model."""

from __future__ import annotations

from typing import Optional

import typer

from ...errors import InputError
from . import FORCE_HELP


def register(app: typer.Typer) -> None:
    @app.command()
    def acquire(
        rig: str = typer.Option(..., "--rig", help="dataset:PATH[,noise=S,noise_seed=N] (noise: fresh additive noise of S x RMS(T) per image, a camera at a fixed exposure), scene:NAME[,lights=64x64,size=128x96,spp=N,seed=N,row_spp=N,independent_noise=1] or session:DIR."),
        out: str = typer.Option(..., "-o", "--out", help="The model store to write (exactly at this path)."),
        batch: Optional[int] = typer.Option(None, "--batch", help="Images per iteration (target rule) [default: 20]; with --eps pixels and lights per batch [default: 10, or a session's]."),
        target_error: Optional[float] = typer.Option(None, "--target-error", help="Stop when the held-out estimate of eq 15 reaches E, or stops improving [default: 0.05]."),
        max_images: Optional[int] = typer.Option(None, "--max-images", help="Target rule: stop at N images at most [default: 400]."),
        method: str = typer.Option("default", "--method", help="Target rule: default (chooses interpolation, kernel Nyström or the smoothed row fit, and rows or columns; on a rig that shows light patterns and does not declare its noise, first measures whether multiplexing pays, then captures with optical Arnoldi or Hadamard patterns where it does), interpolation, kernel-nystrom or smooth-nystrom; or a capture under light patterns, --max-images images in one pass: hadamard, arnoldi (needs the dual setup unless symmetric) or compressive."),
        eps: Optional[float] = typer.Option(None, "--eps", help="The paper's rule instead: stop when e_r / min(r, c) < eps (Figure 3) [0.05 is the paper's; a session's rule]."),
        max_samples: Optional[int] = typer.Option(None, "--max-samples", help="The paper's rule: stop once r or c reaches N."),
        seed: Optional[int] = typer.Option(None, "--seed", help="Seeds the light sequence, k-means and held-out folds [default: 0, or a session's]."),
        gamma: str = typer.Option("auto", "--gamma", help="The final model's kernel: auto, paper or a number."),
        stop_gamma: str = typer.Option("paper", "--stop-gamma", help="The stopping rule's kernel: paper (eq 12-14), auto or a number."),
        truth: Optional[str] = typer.Option(None, "--truth", help="Ground-truth dataset for the eq 15 error, or a partial truth (scene render --test-lights): eq 15 with an interval."),
        symmetric: Optional[bool] = typer.Option(None, "--symmetric/--no-symmetric", help="Sample columns only (default: the rig says)."),
        checkpoint: Optional[str] = typer.Option(None, "--checkpoint", help="Save the loop after every iteration here (.npz); resume from it if it exists."),
        as_json: bool = typer.Option(False, "--json", help="Print the acquisition record as JSON on stdout."),
        force: bool = typer.Option(False, "--force", help=FORCE_HELP),
    ):
        """Capture until the held-out error estimate reaches --target-error (or stops improving, or
        --max-images), choosing interpolation, kernel Nyström or the smoothed row fit; --eps runs the paper's rule (Figure 3)."""
        from ...capture.acquisition import run_acquire
        from ...io.claims import claims
        from ..output import fail, print_json

        try:
            with claims():
                record = run_acquire(rig, out, batch=batch, eps=eps, max_samples=max_samples, seed=seed, gamma=gamma,
                                     stop_gamma=stop_gamma, truth=truth, symmetric=symmetric, checkpoint=checkpoint,
                                     progress=lambda line: typer.echo(line, err=True), force=force,
                                     target_error=target_error, max_images=max_images, method=method)
        except InputError as exc:
            fail(str(exc))
        except BaseException as exc:  # Ctrl-C (Dr.Jit may wrap it when the rig renders), or a bug
            from ..output import interrupted, is_interrupt

            if is_interrupt(exc):
                from pathlib import Path

                kept = checkpoint is not None and Path(checkpoint).exists()
                interrupted(f"the loop's samples are in {checkpoint}, run again to resume" if kept else "")
            raise
        if as_json:
            print_json(record)
            return
        err = record["relative_error"]
        typer.echo(f"{record['rig']}: stopped ({record['stopped']}) after {len(record['iterations'])} iterations, "
                   f"r={record['rows']} c={record['cols']} images={record['images']} method {record['method']} "
                   f"gamma={record['gamma']:.4g}"
                   + (f" estimated error {record['estimated_error']:.4f}" if record["estimated_error"] is not None else "")
                   + (f" relative error {err:.4f}" if err is not None else "")
                   + (" (95 % interval {:.4f}-{:.4f} over test lights)".format(*record["relative_error_interval"])
                      if "relative_error_interval" in record else "") + f"; model {record['model']}")
