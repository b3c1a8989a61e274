"""Rigs: where samples come from. Everything that samples talks to the :class:`Rig` protocol.

Owns: the protocol and what opening a rig gives (``base``), a known matrix (``matrix``,
``dataset:PATH``), the virtual Mitsuba rig (``mitsuba``, ``scene:NAME``), capture sessions of a
physical rig (``session:DIR``: its calibration, ``calibration``; HDR images, ``hdr``; its state,
``session``; its steps plan / ingest / finish, ``session_steps``; the session as a rig,
``session_rig``) and their simulator (``simulator``), and the registry
that opens a rig by its spec (``registry``, :func:`~relume.capture.rigs.registry.open_rig`).

May import: what :mod:`relume.capture` may, and its ``loop`` (a capture session drives the loop of
Figure 3); not ``relume.capture.acquisition``, which sits above the rigs.
"""

from .base import DualPatternRig, PatternRig, Rig, check_light_indices, check_patterns, check_pixel_indices
from .matrix import MatrixRig

__all__ = ["Rig", "PatternRig", "DualPatternRig", "MatrixRig", "check_light_indices", "check_pixel_indices", "check_patterns"]
