"""Solve the posture family through the generic path (``qp.solve_qp``) and check it against Clarabel.

    python scripts/qp_robustness.py                        # seeds 0 1 2, B = 1,024, both structures
    python scripts/qp_robustness.py --seeds 5 --batch 256 --structure dense --out /tmp/x.json

Problems: ``random_posture_qps(default_rng(seed), B)`` in ``posture_general``'s form (a slack
on every row; slack boxes of exactly the slack a row needs, [0, 0] on hard rows). For each
seed and structure ("auto": the slacks eliminated, ``kkt.Separable``; "dense") it prints the
statuses by name, the iteration distribution, and against Clarabel
(qpsolvers, tolerances 1e-12) every problem's violation and objective gap; a problem that is
not SOLVED is listed with Clarabel's answer, so a failure on a solvable problem is shown as
one. Writes JSON with the machine and versions (docs/qp.md, "Why 13 of 3,072 failed").
"""

from __future__ import annotations

import argparse
import itertools
import json
import time

import jax
import jax.numpy as jnp
import numpy as np
import qpsolvers

from vfi_jax import machine as vm  # (importing vfi_jax turns float64 on)
from vfi_jax import qp
from vfi_jax.qp import Status
from vfi_jax.qp.problems import posture_general, random_posture_qps


def clarabel(P, q, A, b, C, l, u, lb, ub):
    """(x or None) from Clarabel at tolerances 1e-12 (C rows have l = −inf: Cx ≤ u)."""
    return qpsolvers.solve_qp(P, q, C, u, A, b, lb, ub, solver="clarabel",
                              tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)


def violation(P, q, A, b, C, l, u, lb, ub, x):
    """Max violation of Ax = b, Cx ≤ u, lb ≤ x ≤ ub."""
    return float(max(np.max(np.abs(A @ x - b)), np.max(np.maximum(C @ x - u, 0)),
                     np.max(np.maximum(lb - x, 0)), np.max(np.maximum(x - ub, 0))))


def run_seed(seed, batch, structure="auto"):
    probs = posture_general(random_posture_qps(np.random.default_rng(seed), batch))
    t = time.perf_counter()
    r = jax.tree_util.tree_map(np.asarray, qp.solve_qp(*map(jnp.asarray, probs), structure=structure))
    seconds = time.perf_counter() - t
    viol, gap, failed = [], [], []
    for i in range(batch):
        one = [a[i] for a in probs]
        P, q = one[0], one[1]
        x_ref = clarabel(*one)
        f_ref = 0.5 * x_ref @ P @ x_ref + q @ x_ref
        v_ref = violation(*one, x_ref)
        if r.status[i] == Status.SOLVED:
            viol.append(violation(*one, r.x[i]))
            gap.append(abs(float(r.objective[i]) - f_ref) / max(abs(f_ref), 1e-3))
        else:
            failed.append(dict(index=i, status=Status(int(r.status[i])).name, iterations=int(r.iterations[i]),
                               primal_residual=float(r.primal_residual[i]), dual_residual=float(r.dual_residual[i]),
                               objective=float(r.objective[i]), clarabel_objective=float(f_ref),
                               clarabel_violation=v_ref))
    names, counts = np.unique(r.status, return_counts=True)
    return dict(seed=seed, B=batch, structure=structure, seconds_with_compile=seconds,
                statuses={Status(int(k)).name: int(c) for k, c in zip(names, counts)},
                iterations=dict(zip(("median", "p90", "p99", "max"),
                                    map(float, np.percentile(r.iterations, [50, 90, 99, 100])))),
                max_violation=max(viol), max_gap=max(gap), failed=failed)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--structure", nargs="+", default=["auto", "dense"], choices=("auto", "dense"),
                    help="solve_qp's structure: the slacks eliminated (auto) or the dense Newton matrix")
    ap.add_argument("--out", default=None, help="JSON file to write")
    a = ap.parse_args()
    rows = []
    for structure, seed in itertools.product(a.structure, a.seeds):
        row = run_seed(seed, a.batch, structure)
        rows.append(row)
        its = row["iterations"]
        print(f"{structure} seed {seed}: {row['statuses']}  iterations median {its['median']:.0f} p99 {its['p99']:.0f} "
              f"max {its['max']:.0f}  SOLVED: max violation {row['max_violation']:.1e}, "
              f"max gap to Clarabel {row['max_gap']:.1e}", flush=True)
        for f in row["failed"]:
            print(f"  problem {f['index']}: {f['status']} after {f['iterations']} it, residuals "
                  f"{f['primal_residual']:.1e} / {f['dual_residual']:.1e}, objective {f['objective']:.9g}; "
                  f"Clarabel {f['clarabel_objective']:.9g} at violation {f['clarabel_violation']:.1e}", flush=True)
    if a.out:
        meta = dict(**vm.device(), device=str(jax.devices()[0]),
                    versions=vm.versions(("vfi_jax", "jax", "jaxlib", "numpy", "qpsolvers", "clarabel")),
                    date=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))
        with open(a.out, "w") as f:
            json.dump(dict(meta=meta, rows=rows), f, indent=1)
        print("wrote", a.out)


if __name__ == "__main__":
    main()
