"""The slow tail of the QP solver's iteration counts, and how its slowest problems converge.

    python scripts/qp_tail.py --batch 8192 --trace 2 --out benchmarks/qp_tail_cpu.json
    python scripts/qp_tail.py --batch 65536 --trace 0 --restart --out benchmarks/qp_tail_restart_cpu.json

A vmapped batch runs as many interior-point iterations as its slowest problem (docs/qp.md,
"The slow tail"), so the tail of the distribution, not its median, sets a GPU's throughput.
This solves the first ``--batch`` problems of the benchmark draw (``scripts/bench_qp.py``'s
family and seed) in one call, prints the percentiles and the histogram of the iteration
counts, and traces the ``--trace`` slowest problems alone: the residuals and the objective
gap against the reference solver after 1, 2, … iterations (each a solve with ``max_iter``
set to that count, so the trace is the solver's own path, not an instrumented copy).
With ``--restart`` the batch is solved again with ``restart=True``, and each problem left
unsolved by either run is listed with its interior margin: the largest r by which every
inequality can hold at once (rows, slack bounds, velocity bounds with q̇_min < q̇_max; fixed
velocities and the equality as equalities), an LP (SciPy HiGHS) — 0 means the feasible set
has no strictly feasible point. Writes JSON with machine, versions and dtype.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax import machine as vm  # (importing vfi_jax turns float64 on)
from vfi_jax import qp
from vfi_jax.qp.problems import random_posture_qps, reference_posture, take

SEED = 20261214  # scripts/bench_qp.py's draw
DRAW = 65536


def trace(p, lane, max_iter):
    """Per iteration k = 1 … (until solved): (k, status, primal residual, dual residual, gap)."""
    one = {k: jnp.asarray(v[lane]) for k, v in p.items()}
    f_ref = reference_posture(take(p, lane))[2]
    rows = []
    for k in range(1, max_iter + 1):
        r = qp.solve_posture_qp(**one, max_iter=k)
        rows.append(dict(iteration=k, status=int(r.status), primal_residual=float(r.primal_residual),
                         dual_residual=float(r.dual_residual),
                         gap=abs(float(r.objective) - f_ref) / abs(f_ref)))
        if int(r.status) == qp.Status.SOLVED:
            break
    return rows


def interior_margin(p):
    """Largest r ≤ 1 with every inequality of problem p (one, NumPy) holding by r (docstring)."""
    from scipy.optimize import linprog

    W, w, s_max = p["W"], p["w"], p["s_max"]
    m, n = W.shape
    soft = np.flatnonzero(s_max > 0)
    free = np.flatnonzero(p["qd_min"] < p["qd_max"])
    k = len(soft)
    E = np.zeros((m, k))
    E[soft, np.arange(k)] = 1.0
    Z, I, one = np.zeros, np.eye, np.ones
    A_ub = np.block([
        [W, -E, one((m, 1))],  # W q̇ − s + r ≤ w
        [Z((k, n)), I(k), one((k, 1))],  # s + r ≤ s_max
        [Z((k, n)), -I(k), one((k, 1))],  # −s + r ≤ 0
        [I(n)[free], Z((len(free), k)), one((len(free), 1))],  # q̇ + r ≤ q̇_max
        [-I(n)[free], Z((len(free), k)), one((len(free), 1))],  # −q̇ + r ≤ −q̇_min
    ])
    b_ub = np.concatenate([w, s_max[soft], Z(k), p["qd_max"][free], -p["qd_min"][free]])
    fixed = np.flatnonzero(p["qd_min"] >= p["qd_max"])
    A_eq = np.block([[p["a_eq"], Z((1, k + 1))], [I(n)[fixed], Z((len(fixed), k + 1))]])
    b_eq = np.concatenate([p["b_eq"], p["qd_min"][fixed]])
    c = np.zeros(n + k + 1)
    c[-1] = -1.0
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq,
                  bounds=[(None, None)] * (n + k) + [(None, 1.0)], method="highs")
    return float(res.x[-1]) if res.status == 0 else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=8192)
    ap.add_argument("--trace", type=int, default=2, help="slowest problems to trace alone")
    ap.add_argument("--max-iter", type=int, default=50, help="longest trace (the solver's default cap)")
    ap.add_argument("--restart", action="store_true", help="solve again with restart=True and list the unsolved")
    ap.add_argument("--out", default="benchmarks/qp_tail_cpu.json")
    a = ap.parse_args()
    p = {k: v[: a.batch] for k, v in random_posture_qps(np.random.default_rng(SEED), DRAW).items()}
    r = qp.solve_posture_qp(**{k: jnp.asarray(v) for k, v in p.items()})
    its = np.asarray(r.iterations)
    pct = {str(q): float(np.percentile(its, q)) for q in (50, 90, 99, 99.9)}
    slowest = [int(i) for i in np.argsort(-its, kind="stable")[: max(a.trace, 10)]]
    print(f"device {jax.devices()[0]}  B = {a.batch}  solved {np.mean(np.asarray(r.status) == 0):.5f}")
    print("iterations: " + "  ".join(f"p{q} {v:g}" for q, v in pct.items()) + f"  max {its.max()}")
    hist = np.bincount(its)
    print("histogram (iterations: problems): " + ", ".join(f"{k}: {c}" for k, c in enumerate(hist) if c))
    print("slowest problems (index: iterations in the batch): " + ", ".join(f"{i}: {its[i]}" for i in slowest))
    traces = {}
    for lane in slowest[: a.trace]:
        traces[lane] = trace(p, lane, a.max_iter)
        print(f"\nproblem {lane} alone: {len(traces[lane])} iterations")
        print("| iteration | status | primal residual | dual residual | objective gap |\n|---|---|---|---|---|")
        for t in traces[lane]:
            print(f"| {t['iteration']} | {t['status']} | {t['primal_residual']:.1e} | {t['dual_residual']:.1e} "
                  f"| {t['gap']:.1e} |")
    unsolved = {}
    if a.restart:
        r2 = qp.solve_posture_qp(**{k: jnp.asarray(v) for k, v in p.items()}, restart=True)
        for name, res in (("without restart", r), ("with restart", r2)):
            lanes = [int(i) for i in np.flatnonzero(np.asarray(res.status) != qp.Status.SOLVED)]
            unsolved[name] = {i: dict(status=int(res.status[i]), iterations=int(res.iterations[i]),
                                      margin=interior_margin(take(p, i))) for i in lanes}
            print(f"\nunsolved {name}: {len(lanes)} of {a.batch}")
            for i, u in unsolved[name].items():
                print(f"  problem {i}: status {u['status']}, {u['iterations']} iterations, "
                      f"interior margin {u['margin']:.1e}")
    meta = dict(**vm.device(), device=str(jax.devices()[0]), dtype="float64", seed=SEED,
                versions=vm.versions(("vfi_jax", "jax", "jaxlib", "numpy", "qpsolvers", "quadprog")),
                date=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))
    with open(a.out, "w") as f:
        json.dump(dict(meta=meta, batch=a.batch, percentiles=pct, max=int(its.max()), histogram=hist.tolist(),
                       slowest={i: int(its[i]) for i in slowest}, traces=traces, unsolved=unsolved), f, indent=1)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
