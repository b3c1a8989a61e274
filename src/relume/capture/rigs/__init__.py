"""Rigs: where samples come from. Everything that samples talks to the :class:`Rig` protocol.

Rigs are registered by scheme (``dataset:PATH``, ``scene:NAME``, ``session:DIR``); see
:func:`open_rig`.
"""

from .base import Rig, check_light_indices, check_pixel_indices
from .matrix import MatrixRig

__all__ = ["Rig", "MatrixRig", "check_light_indices", "check_pixel_indices"]
