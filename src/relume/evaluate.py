"""Validation as in the paper's section 5.1: simulated capture on a known matrix, eq 15 error,
rank of f(A) at 95 % energy, and the evaluation record of DESIGN.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import require
from .method import kernel_nystrom, parse_gamma
from .kernel import kernel_map
from .linalg import DEFAULT_TRUNCATION, Truncation
from .metrics import model_relative_error, rank_at_energy
from .rigs import MatrixRig
from .sampling import uniform_random_samples
from .store import Dataset

METHODS = ("kernel-nystrom", "nystrom")


@dataclass(frozen=True)
class Trial:
    """One simulated capture and reconstruction."""

    seed: int
    relative_error: float
    gamma: float
    rank_fA: int
    seconds: float
    estimated_error: float
    truncation: str

    def record(self) -> dict:
        return {
            "seed": self.seed,
            "relative_error": self.relative_error,
            "gamma": self.gamma,
            "rank_fA": self.rank_fA,
            "seconds": self.seconds,
            "estimated_error": self.estimated_error,
            "truncation": self.truncation,
        }


def run_trial(rig, truth: np.ndarray, samples: int, *, method: str, gamma, seed: int,
              truncation: Truncation = DEFAULT_TRUNCATION, symmetric: bool = False) -> Trial:
    """Sample S pixels and S lights at random (seeded), reconstruct, measure eq 15.

    Parameters
    ----------
    rig : Rig over the full matrix
    truth : ndarray of shape (m, n)
    samples : int
    method : {"kernel-nystrom", "nystrom"}
    gamma : {"auto", "paper"} or float
        Ignored for ``nystrom`` (γ = 1).
    """
    require(method in METHODS, f"method must be one of {METHODS}, got {method!r}")
    s = uniform_random_samples(rig, samples, seed=seed, symmetric=symmetric)
    t0 = time.perf_counter()
    model = kernel_nystrom(s, gamma=1.0 if method == "nystrom" else gamma, truncation=truncation, seed=seed)
    seconds = time.perf_counter() - t0
    fA = kernel_map(s.columns[s.row_index], model.gamma, model.scale, dtype=np.float64)
    return Trial(
        seed=seed,
        relative_error=model_relative_error(model, truth),
        gamma=model.gamma,
        rank_fA=rank_at_energy(fA),
        seconds=seconds,
        estimated_error=float(model.info.get("estimated_error", float("nan"))),
        truncation=model.truncation,
    )


def evaluate_dataset(dataset: Dataset, samples: int, *, method: str = "kernel-nystrom", gamma="auto",
                     trials: int = 1, seed: int = 0, truncation: Truncation = DEFAULT_TRUNCATION,
                     symmetric: bool = False, progress=None) -> dict:
    """The evaluation record of DESIGN.md for one method at one sample count.

    Returns
    -------
    dict
        ``{"dataset", "method", "samples", "trials": [...], "mean_relative_error"}``.
    """
    require(trials >= 1, f"trials must be >= 1, got {trials}")
    gamma = parse_gamma(gamma)
    rig = MatrixRig(dataset.T)
    truth = dataset.matrix()
    results = []
    for k in range(trials):
        results.append(run_trial(rig, truth, samples, method=method, gamma=gamma, seed=seed + k,
                                 truncation=truncation, symmetric=symmetric))
        if progress is not None:
            progress(k + 1, trials, results[-1])
    return {
        "dataset": str(Path(dataset.path).name if dataset.path else "<memory>"),
        "method": method,
        "samples": int(samples),
        "trials": [t.record() for t in results],
        "mean_relative_error": float(np.mean([t.relative_error for t in results])),
    }
