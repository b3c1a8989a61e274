"""The harness the equal-image experiments share (``bench_budget_*.py``, issue 16).

Each experiment loads datasets, spends a budget of ``B`` images the way ``relume evaluate
--budget`` does (:mod:`relume.evaluation.trials`: the Sobol lights of ``relume acquire`` as
columns, random pixels as rows, ``r = c = B/2``), reconstructs, and prints a row per budget and
seed. The pieces here are what every experiment repeats; what each one tries stays in its script.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from relume.capture.rigs import MatrixRig
from relume.capture.sampling import take_samples
from relume.core.interpolation import interpolation_model, light_coordinates
from relume.core.samples import Samples
from relume.evaluation.trials import budget_lights, budget_pixels, budget_split
from relume.io.datasets import load_dataset

#: The left cells' header of a result row (:func:`row_head`).
ROW_HEAD = f"{'images':>6} {'seed':>4}"


def experiment_parser(doc: str, *, budgets: str = "300", seeds: str = "0,1") -> argparse.ArgumentParser:
    """The arguments every experiment takes: ``DATASET [DATASET ...] --budgets B[,B...] --seeds S[,S...]``.

    Parameters
    ----------
    doc : str
        The script's docstring; its first line is the description.
    budgets, seeds : str, keyword-only
        The script's defaults, comma-separated integers.

    Returns
    -------
    argparse.ArgumentParser
        The script adds its own arguments before parsing.
    """
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--budgets", default=budgets)
    ap.add_argument("--seeds", default=seeds)
    return ap


def int_list(text: str) -> list[int]:
    """``"1,2,3"`` as ``[1, 2, 3]``."""
    return [int(x) for x in text.split(",")]


def float_list(text: str) -> list[float]:
    """``"0.25,0.5"`` as ``[0.25, 0.5]``."""
    return [float(x) for x in text.split(",")]


def machine_line() -> str:
    """The first line of every experiment's output: the cores, no GPU, and that the machine was shared."""
    return f"machine: {os.cpu_count()} cores, no GPU, shared with other jobs"


def open_dataset(path: str):
    """A dataset and what the experiments measure on it.

    Returns
    -------
    dataset : relume.io.datasets.Dataset
    T : ndarray of shape (m, n)
        The full transport matrix (the truth).
    rig : relume.capture.rigs.MatrixRig
        A simulated capture of ``T``.
    coordinates : ndarray of shape (n, d)
        The lights' coordinates (:func:`relume.core.interpolation.light_coordinates`).
    """
    ds = load_dataset(path)
    return ds, ds.matrix(), MatrixRig(ds.T), light_coordinates(ds.light_shape, ds.light_positions)


def truth_matrix(path: str | None, T: np.ndarray) -> np.ndarray:
    """What to score against: ``T``, or the matrix of the dataset at ``path`` (``--truth``, an independent render)."""
    return T if path is None else load_dataset(path).matrix()


def dataset_line(path: str, dataset) -> str:
    """The line that opens a dataset's table: ``\\nPATH: image (H, W, C), lights (Ly, Lx)``."""
    return f"\n{path}: image {dataset.image_shape}, lights {dataset.light_shape}"


def row_head(images: int, seed: int) -> str:
    """The left cells of a result row, under :data:`ROW_HEAD`."""
    return f"{images:>6} {seed:>4}"


def sobol_lights(dataset, count: int, *, seed: int) -> np.ndarray:
    """The first ``count`` lights of ``relume acquire``'s sequence on this dataset (:func:`relume.evaluation.trials.budget_lights`)."""
    return budget_lights(dataset.light_shape, count, seed=seed, light_positions=dataset.light_positions)


def budget_samples(rig, dataset, images: int, *, seed: int, row_share: float | None = None) -> Samples:
    """The samples of a budget of ``images`` images: ``r`` random pixels' rows and the first ``c`` Sobol lights.

    Parameters
    ----------
    rig : Rig over the dataset's matrix
    dataset : relume.io.datasets.Dataset
    images : int
        The budget ``B = r + c``.
    seed : int, keyword-only
    row_share : float, keyword-only, optional
        ``r = round(row_share · B)``; by default the split of ``relume evaluate --budget``
        (:func:`relume.evaluation.trials.budget_split`, r = c, the odd image a column).

    Returns
    -------
    Samples
        ``(m, c)`` columns and ``(r·C, n)`` rows (:func:`relume.capture.sampling.take_samples`).
    """
    if row_share is None:
        r, c = budget_split(images)
    else:
        r = int(round(row_share * images))
        c = images - r
    return take_samples(rig, budget_pixels(dataset.image_shape, r, seed=seed), sobol_lights(dataset, c, seed=seed))


def interpolation_baseline(T: np.ndarray, lights, dataset, coordinates, **options):
    """Interpolation over the light plane from the columns ``T[:, lights]`` (every image a column), as a model.

    ``options`` go to :func:`relume.core.interpolation.interpolation_model` (``gamma``, ``seed``);
    no held-out estimate is made.
    """
    return interpolation_model(T[:, lights], lights, dataset.image_shape, dataset.light_shape, coordinates,
                               estimate=False, **options)


def keep_measured(est: np.ndarray, samples: Samples) -> np.ndarray:
    """Put the measured entries back into an estimate ``(m, n)``: the sampled rows and columns as measured (in place)."""
    est[samples.row_index] = samples.rows
    est[:, samples.lights] = samples.columns
    return est


def whole_error(model, truth: np.ndarray) -> float:
    """The error over the whole matrix ``(m, n)``, sampled entries as measured (fair between methods that measure different entries)."""
    return float(np.linalg.norm(model.matrix() - truth) / np.linalg.norm(truth))


def budgets_below(text: str, lights: int) -> list[int]:
    """The budgets of ``--budgets`` under ``lights`` images, in order: a budget of every light leaves nothing to predict."""
    return [B for B in int_list(text) if B < lights]
