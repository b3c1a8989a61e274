"""Write the synthetic RTI capture of docs/import.md: a Lambertian-plus-Blinn-Phong sphere under a
dome of light directions (relume.evaluation.synthetic.shiny_sphere), as a dataset without rows.

    python benchmarks/bench_rti_sphere.py sphere.npz [--lights 60] [--size 64]
    relume evaluate sphere.npz --leave-one-out
    relume evaluate sphere.npz --budget thirds
"""

from __future__ import annotations

import argparse
import json

from relume.evaluation.synthetic import hemisphere_directions, shiny_sphere
from relume.io.datasets import save_dataset


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--lights", type=int, default=60)
    ap.add_argument("--size", type=int, default=64)
    args = ap.parse_args()
    d = hemisphere_directions(args.lights)
    save_dataset(args.out, shiny_sphere(d, size=args.size), light_positions=d,
                 description=json.dumps({"source": "bench_rti_sphere", "lights": "directions", "rows": False}))
    print(f"wrote {args.out}: {args.size}x{args.size} px, {args.lights} light directions")


if __name__ == "__main__":
    main()
