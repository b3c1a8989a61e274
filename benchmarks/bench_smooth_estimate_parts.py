"""The smoothed fit's held-out estimate, part by part, against a clean truth: what noisy rows do to it.

Usage::

    python benchmarks/bench_smooth_estimate_parts.py [--scenes shadow] [--lights 32x32] [--row-spp N]
        [--budget 300] [--seeds 0,1] [--json OUT]

On the captures of ``bench_clean_truth.py`` (64 spp, a seed per image; ``--lights`` and ``--row-spp``
as there, its cache reused), one budget trial per seed as ``evaluate --budget`` takes it (half rows
at random pixels, half Sobol columns). For the smoothed row fit
(``relume.core.smooth_nystrom.smooth_nystrom``) it prints eq 15 (Wang et al. 2009) against the
clean truth, the held-out estimate and its two parts (``info["estimated_error_rows"]``: the
held-out pixels' rows at unsampled lights, scored against the rows as captured;
``info["estimated_error_columns"]``: the held-out lights' columns at unsampled pixels), and, for
comparison, kernel-space interpolation of the same columns (the default's interpolation
candidate, ``relume.core.interpolation.interpolation_model`` with ``gamma="auto"``): its error
and estimate. relume's default compares these estimates to choose; a part scored against noisier
images is the larger one.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_clean_smooth_variants import Scorer  # noqa: E402
from bench_clean_truth import open_clean_rig, save_cache, trial_samples  # noqa: E402

from relume.core.interpolation import interpolation_model  # noqa: E402
from relume.core.smooth_nystrom import smooth_nystrom  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="shadow")
    ap.add_argument("--lights", default="32x32")
    ap.add_argument("--row-spp", type=int, default=None)
    ap.add_argument("--budget", type=int, default=300)
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    print(f"machine: {os.cpu_count()} cores, no GPU; captures at 64 spp, a seed per image, {a.lights} lights, rows at "
          f"{f'{a.row_spp} paths per entry' if a.row_spp else 'a column' + chr(39) + 's paths per row'}; {a.budget} images")
    out = {}
    for scene in a.scenes.split(","):
        spec, opened, cached, truth, cache_path = open_clean_rig(scene, spp=64, independent_noise=True, lights=a.lights,
                                                                 row_spp=a.row_spp)
        recs = []
        for seed in (int(x) for x in a.seeds.split(",")):
            s, coords = trial_samples(cached, opened, a.budget, seed=seed)
            save_cache(cache_path, cached)
            score = Scorer(truth, s)
            m = smooth_nystrom(s, coords, seed=seed)
            interp = interpolation_model(s.columns, s.lights, s.image_shape, s.light_shape, coords, seed=seed, gamma="auto")
            rec = {"seed": seed, "error": score.model(m), "estimate": m.info["estimated_error"],
                   "rows_part": m.info["estimated_error_rows"], "columns_part": m.info["estimated_error_columns"],
                   "interpolation_error": score.model(interp), "interpolation_estimate": interp.info["estimated_error"]}
            recs.append(rec)
            print(f"{spec} seed {seed}: smooth-nystrom eq 15 {rec['error']:.3f}, estimate {rec['estimate']:.3f} "
                  f"(rows' part {rec['rows_part']:.3f}, columns' part {rec['columns_part']:.3f}); kernel-space "
                  f"interpolation of its {s.lights.size} columns: eq 15 {rec['interpolation_error']:.3f}, estimate "
                  f"{rec['interpolation_estimate']:.3f}", flush=True)
        out[scene] = recs
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
