"""relume: capture light transport from a few hundred images and relight it.

The kernel Nyström method (Wang, Dong, Tong, Lin, Guo, "Kernel Nyström method for light
transport", ACM TOG 28(3):29, 2009, doi:10.1145/1531326.1531335).

Main entry points
-----------------
- :func:`kernel_nystrom` (samples -> :class:`Model`), :func:`fit` (a given γ; 1 is plain Nyström)
- :class:`Samples`, :func:`take_samples`, :func:`uniform_random_samples`
- :func:`estimate_gamma` (``"auto"``: held-out, ``"paper"``: eq 12-14)
- :func:`relative_error` (eq 15), :func:`rank_at_energy` (section 5.1)
- :func:`load_dataset`, :func:`save_dataset`, :class:`MatrixRig`
- :func:`relight_images` (a model under point lights, patterns, batches: images;
  :mod:`relume.lighting`), and ``Model.relight_flat`` (flat products ``T · L``).
"""

from . import _startup  # noqa: F401 (first: Ctrl-C during the relume command's imports is one line, exit 130)
from .errors import InputError
from .core.kernel import GammaEstimate, estimate_gamma_paper, inverse_kernel_map, kernel_map, rank_factor
from .core.linalg import DEFAULT_TRUNCATION, Truncation, truncated_pinv
from .core.method import estimate_gamma, kernel_nystrom
from .core.metrics import model_relative_error, rank_at_energy, relative_error
from .core.method import fit
from .core.nystrom import Model, nystrom_matrix, symmetric_nystrom_matrix
from .lighting.lights import IndexLight, PointLight
from .lighting.products import relight_images
from .capture.rigs import MatrixRig, Rig
from .core.samples import Samples
from .capture.sampling import take_samples, uniform_random_samples
from .io.datasets import Dataset, load_dataset, save_dataset

__version__ = "0.1.0"

__all__ = [
    "InputError", "GammaEstimate", "estimate_gamma_paper", "inverse_kernel_map", "kernel_map", "rank_factor",
    "DEFAULT_TRUNCATION", "Truncation", "truncated_pinv", "estimate_gamma", "kernel_nystrom",
    "model_relative_error", "rank_at_energy", "relative_error", "Model", "fit", "nystrom_matrix",
    "symmetric_nystrom_matrix", "MatrixRig", "Rig", "Samples", "take_samples", "uniform_random_samples",
    "Dataset", "load_dataset", "save_dataset", "relight_images", "PointLight", "IndexLight",
]
