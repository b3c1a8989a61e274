"""Capture: choosing lights and pixels, the adaptive loop of Figure 3, rigs.

Owns: the paper's sample choice (lights uniform on the plane, pixels by k-means) and random
sampling for validation (``sampling``), the loop of Figure 3 with its stopping rule, row alignment
and checkpoints (``loop``), the rigs it runs on (:mod:`relume.capture.rigs`: a dataset, the Mitsuba
virtual rig, a physical capture session and its simulator, the registry of rig specs), and an
acquisition from a rig spec to a model on disk (``acquisition``, what ``relume acquire`` runs).
Inside, the imports run
``sampling <- loop <- rigs <- acquisition``.

May import: :mod:`relume.core`, :mod:`relume.io`, :mod:`relume.scenes` (for the virtual rig, lazily)
and the base modules; scipy, scikit-learn and OpenCV. Not lighting, evaluation or the CLI.
"""
