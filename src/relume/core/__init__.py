"""The numerical core: the kernel Nyström method on arrays (paper, section 3).

Owns: the kernel ``f(x) = x^γ``, its inverse and the paper's γ estimator (``kernel``), truncated
pseudoinverses and energy ranks (``linalg``), the :class:`~relume.core.samples.Samples` value
(``samples``), the generalized and symmetric Nyström fit and the :class:`~relume.core.nystrom.Model`
with its blockwise products (``nystrom``), eq 15 and the rank of section 5.1 (``metrics``), the
held-out estimator of the error, γ and the cutoff (``holdout``) and its parts: the random subsets
of unsampled rows and lights it scores and the weights of the units (``subsampling``), one fold's predictions at every cutoff
(``fold_prediction``), the folds and their scores (``holdout_scoring``) and the blow-up check
(``blow_up``); interpolation over the light plane as a model with its own held-out estimate
(``interpolation``), the fits RTI users know (PTM, HSH and RBF over light directions) as models,
with their leave-one-light-out weights (``rti_fits``), models from images under light patterns
(``pattern_models``: Hadamard multiplexing, ``hadamard``; optical Arnoldi, ``arnoldi``), and the method end to end: ``fit``, ``kernel_nystrom`` and relume's default
``relume_default`` (``method``). Inside, the imports run ``kernel, linalg <- samples <- metrics,
nystrom, subsampling, fold_prediction <- holdout_scoring, blow_up <- holdout, interpolation <- method``.

May import: numpy, scipy, threadpoolctl and relume's base modules (``relume.errors``). No file,
image, renderer, cluster or CLI library, and nothing else of relume: everything else builds on it.
"""
