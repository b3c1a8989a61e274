"""The smoothed fit's held-out choice on captures rendered on the rig: its γ grid, and its rows scored at a subset of lights.

Usage::

    python benchmarks/bench_smooth_choice.py [--scenes general,shadow,caustic,interreflection] [--spp 64]
        [--independent-noise] [--budget 300] [--seed 0]

Runs on the captures ``bench_clean_truth.py`` rendered and kept (run it first with the same
settings), against the same 4096-spp partial truths, at one budget and trial seed (``B/2`` rows,
``B/2`` columns). For each scene it fits :func:`relume.core.smooth_nystrom.smooth_nystrom` three
ways and prints eq 15, the held-out estimate, the choice and the seconds:

- as shipped (γ down to 1/8, held-out rows scored at ``SMOOTH_SCORED_LIGHTS`` unseen lights);
- with γ ≥ 1/2 only, the grid before the clean-truth measurements;
- scoring the held-out rows at every unseen light.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_clean_truth import add_trial_arguments, open_clean_rig, trial_samples  # noqa: E402

from relume.core import smooth_nystrom as sn  # noqa: E402
from relume.core.metrics import model_partial_error  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_trial_arguments(ap, scenes="general,shadow,caustic,interreflection")
    a = ap.parse_args(argv)
    print(f"machine: {os.cpu_count()} cores, no GPU (seconds indicative only); captures at {a.spp} spp, "
          f"{'independent' if a.independent_noise else 'one seed'}; {a.budget} images, trial seed {a.seed}")
    shipped = sn.SMOOTH_SCORED_LIGHTS
    for scene in a.scenes.split(","):
        _, opened, cached, truth, _ = open_clean_rig(scene, spp=a.spp, independent_noise=a.independent_noise)
        s, coords = trial_samples(cached, opened, a.budget, seed=a.seed)
        for tag, gammas, scored in (("as shipped", sn.SMOOTH_GAMMAS, shipped),
                                    ("gamma >= 1/2 only", tuple(g for g in sn.SMOOTH_GAMMAS if g >= 0.5), shipped),
                                    ("rows scored at every light", sn.SMOOTH_GAMMAS, 10**9)):
            sn.SMOOTH_SCORED_LIGHTS = scored
            try:
                t0 = time.perf_counter()
                model = sn.smooth_nystrom(s, coords, gammas=gammas, seed=a.seed)
                seconds = time.perf_counter() - t0
            finally:
                sn.SMOOTH_SCORED_LIGHTS = shipped
            e = model_partial_error(model, truth)["relative_error"]
            info = model.info
            print(f"{scene:>16} {tag:<27} eq 15 {e:.4f}  estimate {info['estimated_error']:.4f}  γ {model.gamma:g} "
                  f"λ {info['lambda']:g} μ {info['mu']:g} design {info['design']}  {seconds:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
