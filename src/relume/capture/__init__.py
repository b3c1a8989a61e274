"""Capture: choosing lights and pixels, the adaptive loop of Figure 3, rigs.

Owns: the paper's sample choice (lights uniform on the plane, pixels by k-means) and random
sampling for validation (``sampling``), the union of sample sets and the rows' alignment to the
columns (``sample_sets``), what a loop has measured and its checkpoint file (``checkpoint``), the
loop of Figure 3 with its stopping rule (``paper_loop``), the target rule with its row policy
(``target_loop``), the rigs they run on (:mod:`relume.capture.rigs`: a dataset, the Mitsuba
virtual rig, a physical capture session and its simulator, the registry of rig specs), capture under
light patterns on a pattern rig (``pattern_capture``; compressive sensing, ``compressive``, with
pywavelets), and an
acquisition from a rig spec to a model on disk (``acquisition``, what ``relume acquire`` runs).
Inside, the imports run
``sampling, sample_sets, checkpoint <- paper_loop <- target_loop <- rigs <- acquisition``.

May import: :mod:`relume.core`, :mod:`relume.io`, :mod:`relume.scenes` (for the virtual rig, lazily)
and the base modules; scipy, scikit-learn and OpenCV. Not lighting, evaluation or the CLI.
"""
