"""``relume evaluate``: the validation of section 5.1 on a known matrix (one count, or a sweep), with
the baselines, figures and report of issue 7; and equal images on a rig (``--rig SPEC --truth PATH
--budget B``), rendered on demand and scored against a partial truth (issue 17)."""

from __future__ import annotations

from typing import Optional

import typer

from ...errors import InputError
from . import FORCE_HELP


def register(app: typer.Typer) -> None:
    @app.command()
    def evaluate(
        dataset: Optional[str] = typer.Argument(None, help="A dataset file (.npz or Zarr store); or give --rig and --truth instead."),
        samples: Optional[int] = typer.Option(None, "--samples", help="S: pixels and lights sampled at random per trial (one count)."),
        sweep: Optional[str] = typer.Option(None, "--sweep", help="START:STOP:STEP sample counts, STOP inclusive (e.g. 20:300:20)."),
        budget: Optional[str] = typer.Option(None, "--budget", help="Equal images: IMAGES[,IMAGES...], a sweep START:STOP:STEP, or thirds (a third and two thirds of the lights); every method gets that many images."),
        leave_one_out: bool = typer.Option(False, "--leave-one-out", help="Each light of a light-direction capture predicted from all the others (methods that use lights alone): eq 15, PSNR and SSIM on 8-bit sRGB."),
        method: Optional[str] = typer.Option(None, "--method", help="Comma list of kernel-nystrom, nystrom, interpolation (with --budget also kernel-interpolation, default, smooth-nystrom, and the RTI fits ptm, hsh2, hsh3, rbf; with --leave-one-out interpolation, kernel-interpolation, default, ptm, hsh2, hsh3, rbf) [default: kernel-nystrom; with --budget interpolation,kernel-nystrom,default, on a capture without rows interpolation,kernel-interpolation,default,ptm,hsh2,hsh3,rbf; with --leave-one-out interpolation,default,ptm,hsh2,hsh3,rbf]."),
        gamma: str = typer.Option("auto", "--gamma", help="auto (held-out estimate), paper (eq 12-14) or a number."),
        trials: int = typer.Option(1, "--trials", help="Trials per count, each with its own seed (seed, seed+1, ...)."),
        seed: int = typer.Option(0, "--seed", help="Seed of the first trial."),
        truncation: str = typer.Option("holdout:10", "--truncation", help="Pseudoinverse rule RULE:VALUE (holdout, relative, energy, noise)."),
        symmetric: bool = typer.Option(False, "--symmetric", help="Symmetric dataset (light_shape == (H, W)): sample columns only."),
        rig: Optional[str] = typer.Option(None, "--rig", help="Capture on this rig instead of a DATASET (with --budget, --samples or --sweep; scene:NAME[,lights=LXxLY,size=WxH,spp=N,seed=N,row_spp=N,independent_noise=1], dataset:PATH, session:DIR), every image rendered once per run."),
        truth: Optional[str] = typer.Option(None, "--truth", help="With --rig: the ground truth, a partial truth (scene render --test-lights: eq 15 with a 95 % interval) or a dataset [default: the rig's own matrix, if it has one]."),
        report: Optional[str] = typer.Option(None, "--report", help="Write report.html (figures 7-10, 12, baselines) and results.json here."),
        as_json: bool = typer.Option(False, "--json", help="Print the result as JSON on stdout."),
        force: bool = typer.Option(False, "--force", help="With --report: " + FORCE_HELP),
    ):
        """Simulate captures (section 5.1) on a known matrix, or capture on a rig (--rig, --truth), and report the eq 15 error.

        One count and one method print the evaluation record; a sweep, several methods or a
        report print {"dataset", "results"} with one record per count and method. With --budget
        every method gets the same number of images (records carry "images"); with --rig and
        --truth they capture on the rig (columns and rows rendered on demand, each once per run)
        and against a partial truth every record carries "relative_error_interval".
        """
        from ...io.atomic import check_output, recover
        from ...io.claims import claims
        from ..output import fail, print_json
        from ...evaluation.rig_budget import evaluate_budgets
        from ...evaluation.light_holdout import (COLUMN_METHODS, LOO_DEFAULT_METHODS, check_column_methods,
                                                 evaluate_leave_one_out, has_rows, third_budgets)
        from ...evaluation.trials import (BUDGET_DEFAULT_METHODS, BUDGET_METHODS, evaluate_sweep, parse_budgets,
                                          parse_methods, parse_sweep)
        from ...core.linalg import Truncation
        from ...io.datasets import load_dataset

        def progress(S, m, k, n, t):
            typer.echo(f"S={S} {m} trial {k}/{n}: error {t.relative_error:.4f} estimate {t.estimated_error:.4f} "
                       f"gamma {t.gamma:.3g} ({t.seconds:.2f} s)", err=True)

        def budget_progress(B, m, k, n, t):
            typer.echo(f"images={B} {m} trial {k}/{n}: {t.method} r={t.rows} c={t.cols} error {t.relative_error:.4f} "
                       f"estimate {t.estimated_error:.4f} ({t.seconds:.2f} s)", err=True)

        try:
            with claims():
                given = [name for name, v in (("--samples", samples), ("--sweep", sweep), ("--budget", budget),
                                              ("--leave-one-out", True if leave_one_out else None)) if v is not None]
                if len(given) != 1:
                    raise InputError("give exactly one of --samples S, --sweep START:STOP:STEP, --budget IMAGES[,IMAGES...] "
                                     f"or --leave-one-out, got {', '.join(given) or 'none'}")
                if leave_one_out and rig is not None:
                    raise InputError("--leave-one-out is for a DATASET (every light captured), got --rig")
                if leave_one_out and report is not None:
                    raise InputError("--report is for --budget, --samples or --sweep, got --leave-one-out")
                if (dataset is None) == (rig is None):
                    raise InputError("give a DATASET or --rig SPEC (with --truth PATH), "
                                     f"got {'both' if dataset is not None else 'neither'}")
                if rig is None and truth is not None:
                    raise InputError(f"--truth is for --rig (a DATASET is its own truth), got --truth {truth!r} with DATASET {dataset!r}")
                if rig is not None and symmetric:
                    raise InputError("--symmetric is for a DATASET (a rig says whether it is symmetric), got --symmetric with --rig")
                thirds = budget is not None and budget.strip() == "thirds"
                if thirds and rig is not None:
                    raise InputError("--budget thirds is for a DATASET (its lights are counted), got --rig")
                if leave_one_out:
                    counts = []
                    methods = parse_methods(method, COLUMN_METHODS) if method is not None else list(LOO_DEFAULT_METHODS)
                elif budget is not None:
                    counts = [] if thirds else parse_budgets(budget)
                    methods = parse_methods(method, BUDGET_METHODS) if method is not None else list(BUDGET_DEFAULT_METHODS)
                else:
                    counts = [samples] if samples is not None else parse_sweep(sweep)
                    methods = parse_methods(method if method is not None else "kernel-nystrom")
                rule = Truncation.parse(truncation)
                if rig is not None:
                    result, images = _evaluate_rig(rig, truth, counts, methods=methods, gamma=gamma, trials=trials, seed=seed,
                                                   truncation=rule, report=report, force=force, budget=budget is not None,
                                                   progress=lambda line: typer.echo(line, err=True))
                    if report is not None:
                        from ...evaluation.report import write_budget_report

                        result = write_budget_report(result, report, force=force, images=images)
                    _print_rig(result, report, as_json)
                    return
                if report is not None:
                    check_output(report, "report", inputs=(("DATASET", dataset),), force=force, what="--report", make_parents=True)
                recover(dataset)  # an old store a killed writer left aside is put back first
                ds = load_dataset(dataset)
                if leave_one_out:
                    def loo_progress(r):
                        typer.echo(f"leave-one-out {r['method']}: error {r['relative_error']:.4f} PSNR {r['psnr']:.2f} dB "
                                   f"SSIM {r['ssim']:.4f} ({r['seconds']:.2f} s)", err=True)

                    result = evaluate_leave_one_out(ds, methods, seed=seed, progress=loo_progress)
                    _print_leave_one_out(result, as_json)
                    return
                if budget is not None and not has_rows(ds):
                    if method is None:
                        methods = list(COLUMN_METHODS)
                    check_column_methods(ds, methods)
                    typer.echo(f"{dataset}: no dual setup (description \"rows\": false): only methods that use lights "
                               f"alone compete ({', '.join(COLUMN_METHODS)})", err=True)
                if thirds:
                    counts = third_budgets(ds)
                if budget is not None:
                    result = evaluate_budgets(ds, counts, methods=methods, gamma=gamma, trials=trials, seed=seed,
                                              truncation=rule, progress=budget_progress, symmetric=symmetric)
                else:
                    result = evaluate_sweep(ds, counts, methods=methods, gamma=gamma, trials=trials, seed=seed, truncation=rule,
                                            symmetric=symmetric, progress=progress)
                if report is not None:
                    from ...evaluation.report import write_budget_report, write_report

                    if budget is not None:
                        result = write_budget_report(result, report, force=force)
                    else:
                        result = write_report(ds, result, report, gamma=gamma, seed=seed, truncation=rule, symmetric=symmetric,
                                              progress=lambda line: typer.echo(line, err=True), force=force)
        except InputError as exc:
            fail(str(exc))
        except BaseException as exc:  # Ctrl-C during a rig's renders (Dr.Jit may wrap it), or a bug
            from ..output import interrupted, is_interrupt

            if is_interrupt(exc):
                interrupted("no report was written" if report is not None else "")
            raise
        single = samples is not None and len(methods) == 1 and report is None
        if as_json:
            print_json(result["results"][0] if single else result)
            return
        if budget is not None:
            typer.echo(f"{result['dataset']}: equal images (brute force: {result['brute_force_images']} images, error 0)")
            scored = any("mean_psnr" in r for r in result["results"])
            typer.echo(f"{'images':>7} {'method':>20} {'error':>9} {'estimate':>9}"
                       + (f" {'PSNR dB':>8} {'SSIM':>7}" if scored else "") + f" {'chosen (per trial)':>20}")
            for record in result["results"]:
                chosen = ",".join(t["method"] for t in record["trials"])
                images = (f" {record['mean_psnr']:>8.2f} {record['mean_ssim']:>7.4f}" if scored else "")
                typer.echo(f"{record['images']:>7} {record['method']:>20} {record['mean_relative_error']:>9.4f} "
                           f"{record['mean_estimated_error']:>9.4f}{images} {chosen:>20}")
            _print_targets(result)
            if report is not None:
                typer.echo(f"report: {report}/report.html, {report}/results.json")
            return
        for record in result["results"]:
            typer.echo(f"{record['dataset']}  method {record['method']}  samples {record['samples']}")
            typer.echo(f"{'seed':>6} {'error':>9} {'estimate':>9} {'gamma':>8} {'rank f(A)':>9} {'seconds':>8}")
            for t in record["trials"]:
                typer.echo(f"{t['seed']:>6} {t['relative_error']:>9.4f} {t['estimated_error']:>9.4f} {t['gamma']:>8.3g} "
                           f"{t['rank_fA']:>9} {t['seconds']:>8.2f}")
            typer.echo(f"mean relative error {record['mean_relative_error']:.4f}")
        if report is not None:
            typer.echo(f"report: {report}/report.html, {report}/results.json")


def _print_targets(result: dict) -> None:
    """The user's question under the budget table: per method, the images needed to reach each of
    :data:`relume.evaluation.trials.ERROR_TARGETS` (mean eq 15 error), or that no budget run did."""
    from ...evaluation.trials import images_to_reach

    need = images_to_reach(result["results"])
    budgets = sorted({int(r["images"]) for r in result["results"]})
    typer.echo(f"images needed for eq 15 error (mean over trials), among the budgets run ({', '.join(map(str, budgets))}):")
    for m, n in need.items():
        parts = [f"{t * 100:g} %: {b} images" if b is not None else f"{t * 100:g} %: not reached within the budgets"
                 for t, b in n["images"].items()]
        if any(b is None for b in n["images"].values()):
            parts.append(f"lowest {n['lowest_error']:.4f} at {n['lowest_at']} images")
        typer.echo(f"{m:>20}  " + "; ".join(parts))


def _print_leave_one_out(result: dict, as_json: bool) -> None:
    from ..output import print_json

    if as_json:
        print_json(result)
        return
    rows = "" if result["rows"] else ", no dual setup: methods that use lights alone"
    typer.echo(f"{result['dataset']}: leave-one-light-out over {result['lights']} lights{rows}")
    typer.echo(f"{'method':>22} {'error':>9} {'PSNR dB':>8} {'SSIM':>7} {'gamma':>6} {'seconds':>8}")
    for r in result["results"]:
        how = f" ({r['chosen']})" if r.get("chosen") else " (closed form)" if r.get("closed_form") else ""
        typer.echo(f"{r['method'] + how:>22} {r['relative_error']:>9.4f} {r['psnr']:>8.2f} {r['ssim']:>7.4f} "
                   f"{r['gamma']:>6.3g} {r['seconds']:>8.2f}")


def _evaluate_rig(spec: str, truth, counts, *, methods, gamma, trials, seed, truncation, report, force, budget, progress):
    """Open the rig and the truth, check they belong together, run every method at every budget
    (``budget``) or sample count."""
    from ...capture.rigs.registry import open_rig
    from ...capture.acquisition import check_truth_for_rig
    from ...evaluation.rig_budget import evaluate_budgets_on_rig, evaluate_sweep_on_rig
    from ...io.atomic import check_output, recover
    from ...io.datasets import load_dataset, load_truth

    scheme, _, where = str(spec).partition(":")
    inputs = ((f"--rig {spec}", where if scheme in ("dataset", "session") else None), ("--truth", truth))
    if report is not None:
        check_output(report, "report", inputs=inputs, force=force, what="--report", make_parents=True)
    opened = open_rig(spec)
    if opened.symmetric and not budget:
        raise InputError(f"--rig {spec!r} must not be symmetric (columns only) for --samples or --sweep, which sample rows "
                         "and columns: use --budget (every image a column and a row), got a symmetric rig")
    if truth is not None:
        recover(truth)  # an old store a killed writer left aside is put back first
        data = load_truth(truth)
        check_truth_for_rig(data, opened.rig, where=f"--truth {truth!r}", rig_description=opened.description)
    elif opened.truth is not None:  # dataset:PATH knows its matrix
        data, truth = load_dataset(where), where
    else:
        raise InputError(f"--rig {spec!r} needs --truth PATH (a partial truth: relume scene render NAME --test-lights K), "
                         "the rig knows no matrix of its own, got none")

    def say(B, m, k, n, t):
        iv = t.partial.get("relative_error_interval") if t.partial else None
        progress(f"images={B} {m} trial {k}/{n}: {t.method} r={t.rows} c={t.cols} error {t.relative_error:.4f}"
                 + (f" [{iv[0]:.4f}, {iv[1]:.4f}]" if iv else "") + f" estimate {t.estimated_error:.4f} ({t.seconds:.2f} s)")

    def say_sweep(S, m, k, n, t):
        iv = t.get("relative_error_interval")
        progress(f"S={S} {m} trial {k}/{n}: error {t['relative_error']:.4f}" + (f" [{iv[0]:.4f}, {iv[1]:.4f}]" if iv else "")
                 + f" estimate {t['estimated_error']:.4f} gamma {t['gamma']:.3g} ({t['seconds']:.2f} s)")

    run = evaluate_budgets_on_rig if budget else evaluate_sweep_on_rig
    extra = {"symmetric": True} if opened.symmetric else {}
    ev = run(opened.rig, data, counts, methods=methods, gamma=gamma, trials=trials, seed=seed, truncation=truncation,
             light_positions=opened.light_positions, name=spec, truth_path=str(truth), progress=say if budget else say_sweep,
             **extra)
    return ev.result, ev.images


def _print_rig(result: dict, report, as_json: bool) -> None:
    from ..output import print_json

    if as_json:
        print_json(result)
        return
    tr, rd = result["truth"], result["rendered"]
    kind = (f"partial truth, {tr['test_lights']} test lights, {tr['test_pixels']} test pixels" if tr["partial"]
            else "full truth")
    what = "equal images" if result.get("budget") else "random samples (section 5.1)"
    typer.echo(f"{result['rig']}: {what} against {tr['path']} ({kind}); brute force: {result['brute_force_images']} images")
    typer.echo(f"rendered {rd['columns']} columns + {rd['rows']} rows = {rd['images']} images in {rd['seconds']:.1f} s "
               f"({rd['asked']} asked for by every method and count)")
    last = "chosen (per trial)" if result.get("budget") else "samples S"
    typer.echo(f"{'images':>7} {'method':>20} {'error':>9} {'95 % interval':>19} {'estimate':>9} {last:>20}")
    for record in result["results"]:
        chosen = ",".join(t["method"] for t in record["trials"]) if result.get("budget") else str(record["samples"])
        iv = record.get("relative_error_interval")
        ivs = f"[{iv[0]:.4f}, {iv[1]:.4f}]" if iv else "-"
        typer.echo(f"{record['images']:>7} {record['method']:>20} {record['mean_relative_error']:>9.4f} {ivs:>19} "
                   f"{record['mean_estimated_error']:>9.4f} {chosen:>20}")
    if result.get("budget"):
        _print_targets(result)
    if report is not None:
        typer.echo(f"report: {report}/report.html, {report}/results.json")
