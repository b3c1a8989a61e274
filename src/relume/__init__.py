"""relume: capture light transport from a few hundred images and relight it.

The kernel Nyström method (Wang, Dong, Tong, Lin, Guo, "Kernel Nyström method for light
transport", ACM TOG 28(3):29, 2009, doi:10.1145/1531326.1531335).

Main entry points
-----------------
- :func:`acquire_to_target` (what ``relume acquire`` runs: capture on a rig until the held-out
  estimate reaches a target, relume's choice of reconstruction) and :func:`acquire` (the paper's
  adaptive capture, Figure 3)
- :func:`kernel_nystrom` (samples -> :class:`Model`), :func:`fit` (a given γ; 1 is plain Nyström),
  :func:`relume_default` (the default's choice among interpolation and the row fits)
- :class:`Samples`, :func:`take_samples`, :func:`uniform_random_samples`
- :func:`estimate_gamma` (``"auto"``: held-out, ``"paper"``: eq 12-14)
- :func:`relative_error` (eq 15), :func:`model_relative_error`, :func:`rank_at_energy` (section 5.1)
- :func:`load_dataset`, :func:`save_dataset`, :func:`load_model`, :func:`save_model`, :class:`MatrixRig`
- :func:`relight_images` (a model under point lights, patterns, batches: images;
  :mod:`relume.lighting`), and ``Model.relight_flat`` (flat products ``T · L``).

The kernel, the pseudoinverse rules and the dense reference forms of eq 2-7 live in
:mod:`relume.core` (``relume.core.kernel``, ``relume.core.linalg``, ``relume.core.nystrom``).
"""

from . import _startup  # noqa: F401 (first: Ctrl-C during the relume command's imports is one line, exit 130)
from .errors import InputError
from .core.linalg import DEFAULT_TRUNCATION, Truncation
from .core.method import estimate_gamma, fit, kernel_nystrom, relume_default
from .core.metrics import model_relative_error, rank_at_energy, relative_error
from .core.nystrom import Model
from .lighting.lights import IndexLight, PointLight
from .lighting.products import relight_images
from .capture.rigs import MatrixRig, Rig
from .core.samples import Samples
from .capture.sampling import take_samples, uniform_random_samples
from .capture.paper_loop import acquire
from .capture.target_loop import acquire_to_target
from .io.datasets import Dataset, load_dataset, save_dataset
from .io.models import load_model, save_model

__version__ = "0.1.0"

__all__ = [
    "InputError", "DEFAULT_TRUNCATION", "Truncation", "estimate_gamma", "fit", "kernel_nystrom", "relume_default",
    "model_relative_error", "rank_at_energy", "relative_error", "Model", "IndexLight", "PointLight",
    "relight_images", "MatrixRig", "Rig", "Samples", "take_samples", "uniform_random_samples", "acquire",
    "acquire_to_target", "Dataset", "load_dataset", "save_dataset", "load_model", "save_model",
]
