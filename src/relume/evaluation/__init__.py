"""Evaluation (the validation of the paper's section 5): simulated captures of a known matrix, baselines, figures, report.

Owns: trials, sweeps and the evaluation record (``trials``), the interpolation and Haar baselines
(``baselines``), equal images on a rig against a partial truth (``rig_budget``), leave-one-light-out and PSNR/SSIM on 8-bit sRGB for captures of lights alone (``light_holdout``), the figures and HTML report (``report``), synthetic transport (``synthetic``,
``synthetic_models``), and the demo (``demo``, ``make demo``).

May import: :mod:`relume.core`, :mod:`relume.io`, :mod:`relume.scenes` (the demo's ground truth),
:mod:`relume.capture` (rigs and random sampling) and the base modules; matplotlib and PyWavelets
(lazily). Not lighting or the CLI.
"""
