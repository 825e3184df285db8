"""Compare two planner variants the way the paper does (§6): BEST on two experiments.

An experiment is a JSONL file, one plan per line, as ``scripts/plan_all.py --jsonl FILE --label
NAME`` or ``vfi-jax plan SCENARIO --draws N --label NAME`` append them (docs/statistics.md).
This compares two arms — two files, or the two labels of one file — on stance changes and
planning time (compile excluded) of the plans that reached the goal, with Kruschke's BEST (each
arm a t-distribution; NumPyro NUTS): the difference of means, the effect size with its 95 %
HDI, and the decision against a ROPE of ±0.1. Without arguments it compares the two arms of
benchmarks/experiment_flat_shift.jsonl (flat_ground, five seeds, with and without the shifting
stage). Under a minute on 2 CPU cores.

    python examples/05_compare_variants.py [A.jsonl B.jsonl | ONE.jsonl]
"""

import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from vfi_jax.stats import best, load_runs

EXAMPLE = Path(__file__).resolve().parent.parent / "benchmarks" / "experiment_flat_shift.jsonl"
METRICS = {
    "stance changes": lambda r: r["n_stance_changes"],
    # a pooled plan's cost is its share of the pool's time (docs/pool.md); a plan alone's is its planning time
    "planning time (s)": lambda r: r.get("pool_share_s", r["planning_time_s"] - r["compile_time_s"]),
}


def arms(paths):
    """{name: runs} of the two arms: one per file, or the labels of one file."""
    if len(paths) == 2:
        return {Path(p).stem: load_runs(p) for p in paths}
    groups = defaultdict(list)
    for r in load_runs(paths[0] if paths else EXAMPLE):
        groups[r.get("label", "")].append(r)
    if len(groups) != 2:
        raise SystemExit(f"expected two labels in one file, found {sorted(groups)}")
    return dict(groups)


def main(paths):
    (a, runs_a), (b, runs_b) = arms(paths).items()
    print(f"A = {a!r}: {len(runs_a)} plans; B = {b!r}: {len(runs_b)} plans")
    for name, metric in METRICS.items():
        y_a = np.array([metric(r) for r in runs_a if r["reached_goal"]], float)
        y_b = np.array([metric(r) for r in runs_b if r["reached_goal"]], float)
        s = best(y_a, y_b, seed=0).summary()
        print(f"{name}: A {y_a.mean():.1f}, B {y_b.mean():.1f}; A − B {s['difference_mean']:.2f}, "
              f"95 % HDI {np.round(s['difference_hdi'], 2)}")
        print(f"  effect size {s['effect_size_mean']:.2f}, HDI {np.round(s['effect_size_hdi'], 2)}, P(below / in / "
              f"above the ROPE) {s['p_below_rope']:.2f} / {s['p_in_rope']:.2f} / {s['p_above_rope']:.2f}: "
              f"{s['decision']}")


if __name__ == "__main__":
    main(sys.argv[1:])
