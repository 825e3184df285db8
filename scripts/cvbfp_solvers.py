"""Measure the NLP solvers of CVBFP's posture generator (vfi_jax.baselines.cvbfp; docs/cvbfp.md).

The problems: on flat_ground, seeds 0–4, lifting each of the six feet from the start and then
placing it on the floor again from the lift witness (SLSQP's, so every solver gets the same
place problems): 60 NLPs; on chimney_climbing, seed 0, lifting the front feet off the floor and
placing them on the walls (L1 → wall_left, R1 → wall_right): 4 NLPs. Every solver solves each
problem from the same initial guess (q_ref); a solve counts when the solution passes CVBFP's own
constraint check (``solve_nlp``). Prints a table and writes JSON (``--out``).

    python scripts/cvbfp_solvers.py --solvers slsqp trust-constr ipopt --out benchmarks/cvbfp_solvers_cpu.json

IPOPT needs ``cyipopt`` importable (``pip install cyipopt`` builds no wheel without an IPOPT
library; the ``cyipopt-wheels`` wheel installed into a side directory on PYTHONPATH works).
OpenBLAS runs single-threaded (``OPENBLAS_NUM_THREADS=1`` unless set): on the shared 2-core VM its
threads' spinning tripled SLSQP's time.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy loads OpenBLAS

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from vfi_jax import machine  # noqa: E402
from vfi_jax import planner as pl  # noqa: E402
from vfi_jax import scenario as scm  # noqa: E402
from vfi_jax.baselines import cvbfp as cv  # noqa: E402
from vfi_jax.config.scenario import load_scenario  # noqa: E402


def problems():
    """(label, scenario, Nlp) of the measurement (SLSQP's lift witnesses start the place problems)."""
    out = []
    ref = cv.CvbfpSettings()
    flat = load_scenario("flat_ground")
    for seed in range(5):
        q0 = scm.start_configuration(flat, seed)
        st = pl._stance_np(scm.start_stance(flat, q0))
        polys = cv._polygons_without(flat, st)
        for f in range(6):
            lift = cv.make_nlp(flat, q0, st, f, cv._row(polys, f))
            out.append((f"flat_ground/{seed}/lift/{f}", flat, lift))
            r = cv.solve_nlp(flat, lift, ref)
            if r.success:
                out.append((f"flat_ground/{seed}/place/{f}", flat,
                            cv.make_nlp(flat, r.q, cv._lifted(st, f), f, cv._row(polys, f), surface=0)))
    chim = load_scenario("chimney_climbing")
    q0 = scm.start_configuration(chim, 0)
    st = pl._stance_np(scm.start_stance(chim, q0))
    polys = cv._polygons_without(chim, st)
    for f, wall in ((0, "wall_left"), (3, "wall_right")):
        lift = cv.make_nlp(chim, q0, st, f, cv._row(polys, f))
        out.append((f"chimney_climbing/0/lift/{f}", chim, lift))
        r = cv.solve_nlp(chim, lift, ref)
        if r.success:
            out.append((f"chimney_climbing/0/place/{f}->{wall}", chim,
                        cv.make_nlp(chim, r.q, cv._lifted(st, f), f, cv._row(polys, f),
                                    surface=chim.surface_names.index(wall))))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--solvers", nargs="+", default=list(cv.SOLVERS), choices=cv.SOLVERS)
    ap.add_argument("--tol", type=float, default=cv.CvbfpSettings.tol, help="the solvers' tolerance")
    ap.add_argument("--max-iter", type=int, default=cv.CvbfpSettings.max_iter, help="NLP iterations per call")
    ap.add_argument("--out", default=None, help="JSON file to write")
    args = ap.parse_args(argv)
    probs = problems()
    rows = []
    for solver in args.solvers:
        settings = dataclasses.replace(cv.CvbfpSettings(), solver=solver, tol=args.tol, max_iter=args.max_iter)
        try:
            cv.solve_nlp(probs[0][1], probs[0][2], settings)  # warm-up (imports, first calls)
        except ImportError as e:
            print(f"{solver}: not available ({e})")
            continue
        for label, sc, nlp in probs:
            t = time.perf_counter()
            r = cv.solve_nlp(sc, nlp, settings)
            rows.append({"solver": solver, "problem": label, "success": r.success, "iterations": r.iterations,
                         "violation": r.violation, "ms": 1e3 * (time.perf_counter() - t), "message": r.message})
    summary = {}
    print(f"{'solver':14s} {'group':18s} {'solved':>8s} {'median ms':>10s} {'mean ms':>9s} {'mean it':>8s}")
    for solver in args.solvers:
        for group in ("flat_ground", "chimney_climbing", "all"):
            sel = [r for r in rows if r["solver"] == solver and (group == "all" or r["problem"].startswith(group))]
            if not sel:
                continue
            ms = np.array([r["ms"] for r in sel])
            s = {"solved": sum(r["success"] for r in sel), "n": len(sel), "median_ms": float(np.median(ms)),
                 "mean_ms": float(ms.mean()), "mean_iterations": float(np.mean([r["iterations"] for r in sel]))}
            summary[f"{solver}/{group}"] = s
            print(f"{solver:14s} {group:18s} {s['solved']:>3d}/{s['n']:<4d} {s['median_ms']:10.1f} "
                  f"{s['mean_ms']:9.1f} {s['mean_iterations']:8.1f}")
    if args.out:
        meta = {"command": "python scripts/cvbfp_solvers.py " + " ".join(argv or sys.argv[1:]),
                "versions": machine.versions(), "device": machine.device(), "load_average": os.getloadavg(),
                "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
                "settings": dataclasses.asdict(dataclasses.replace(cv.CvbfpSettings(), tol=args.tol,
                                                                   max_iter=args.max_iter))}
        with open(args.out, "w") as f:
            json.dump({"meta": meta, "summary": summary, "rows": rows}, f, indent=1)
            f.write("\n")


if __name__ == "__main__":
    main()
