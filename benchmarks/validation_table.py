"""The README's validation table from ``relume evaluate ... --report DIR`` outputs.

    python benchmarks/validation_table.py out/shadow/results.json out/general/results.json ...

Per dataset: mean eq 15 error of Nyström and kernel Nyström at 50, 100, 150, 250 samples (where the
sweep has them), the smallest swept count whose mean error is at most 5 % and 10 %, γ estimated
(auto, at the report's figure count) and best (of the Figure 10 sweep at that count), and the
Haar coefficient count for 5 % error.
"""

from __future__ import annotations

import json
import sys

COUNTS = (50, 100, 150, 250)
TARGETS = (0.05, 0.10)


def first_below(records, target):
    for r in sorted(records, key=lambda r: r["samples"]):
        if r["mean_relative_error"] <= target:
            return str(r["samples"])
    top = max(r["samples"] for r in records)
    return f"> {top}"


def row(path: str) -> str:
    data = json.load(open(path))
    recs = data["results"] + data["report"].get("comparison", [])
    by = {}
    for r in recs:
        by.setdefault(r["method"], {})[r["samples"]] = r
    cells = [data["dataset"]]
    for S in COUNTS:
        n, k = by.get("nystrom", {}).get(S), by.get("kernel-nystrom", {}).get(S)
        cells.append("-" if n is None or k is None else f"{n['mean_relative_error']:.3f} / {k['mean_relative_error']:.3f}")
    for t in TARGETS:
        cells.append(f"{first_below(by['nystrom'].values(), t)} / {first_below(by['kernel-nystrom'].values(), t)}")
    rep = data["report"]
    cells.append(f"{rep['gamma_estimated']:.3g} / {rep['gamma_best']:.3g} (S = {rep['figure_samples']})")
    cells.append(str(rep["haar_coefficients_5pct"]))
    return "| " + " | ".join(cells) + " |"


def main():
    head = (["dataset"] + [f"error at {S} (N / KN)" for S in COUNTS] + [f"S for {int(t * 100)} % (N / KN)" for t in TARGETS]
            + ["γ estimated / best", "Haar coefficients (5 %)"])
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for p in sys.argv[1:]:
        print(row(p))


if __name__ == "__main__":
    main()
