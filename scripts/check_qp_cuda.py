"""Build the CUDA kernel of the posture QP, check it against the XLA path, and time it.

    python scripts/check_qp_cuda.py --sizes 8192 65536 --warps 1 2 --maxrreg 0 200 184 --out OUT.json

On the benchmark's problems (``scripts/bench_qp.py``: seed 20261214, the first B of one draw
of 65,536; reference optima of the first 300 in ``tests/data/qp_reference.json``): for the
first size, the agreement of ``backend="cuda"`` with the XLA path (``"ipm"``) — statuses,
iterations, max |Δq̇| and |Δ objective| on lanes both solved, max violation, max objective
gap — and for every size the kernel's QP/s per setting of warps per block and register cap
(best of ``--reps`` calls). Prints ptxas's resource report of the build (registers, spills, stack) and writes
everything as JSON.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import itertools
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax import machine as vm  # (importing vfi_jax turns float64 on)
from vfi_jax import qp
from vfi_jax.qp.backends import cuda as qp_cuda
from vfi_jax.qp.problems import posture_cost, posture_violation, random_posture_qps, take

SEED, DRAW = 20261214, 65536


def best_time(fn, reps):
    jax.block_until_ready(fn())
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[8192, 65536])
    ap.add_argument("--warps", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--maxrreg", type=int, nargs="+", default=[0],
                    help="register caps to compare (nvcc -maxrregcount; 0: none, qp_cuda.MAXRREG)")
    ap.add_argument("--dtypes", nargs="+", default=["float64"])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--ref-file", default="tests/data/qp_reference.json")
    ap.add_argument("--out", default="qp_cuda_check.json")
    a = ap.parse_args()

    t = time.perf_counter()
    with concurrent.futures.ThreadPoolExecutor(len(a.maxrreg)) as pool:  # nvcc runs in parallel
        reports = list(pool.map(lambda r: qp_cuda.ptxas_report(maxrreg=r or None), a.maxrreg))
    build_s = time.perf_counter() - t
    report = dict(zip(map(str, a.maxrreg), reports))
    print(f"built {len(reports)} libraries in {build_s:.1f} s (0 if cached)")
    for r, text in report.items():
        print(f"-maxrregcount {r}:", " | ".join(line.strip() for line in text.splitlines()
                                                if "spill" in line or "registers" in line))
    defaults = qp_cuda.WARPS, qp_cuda.MAXRREG
    probs = random_posture_qps(np.random.default_rng(SEED), DRAW)
    with open(a.ref_file) as f:
        f_ref = json.load(f)
    out = dict(meta=dict(**vm.device(), device=str(jax.devices()[0]), jax=jax.__version__,
                         date=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())),
               ptxas=report, build_s=build_s, agreement=[], timing=[])
    for dt in a.dtypes:
        dtype = jnp.dtype(dt)
        B = a.sizes[0]
        args = {k: jnp.asarray(v[:B], dtype) for k, v in probs.items()}
        sub = {k: v[:B] for k, v in probs.items()}
        r = jax.tree_util.tree_map(np.asarray, qp.solve_posture_qp(**args, backend="cuda"))
        x = jax.tree_util.tree_map(np.asarray, qp.solve_posture_qp(**args))
        both = (r.status == 0) & (x.status == 0)
        qd, s = r.qd.astype(np.float64), r.s.astype(np.float64)
        viol = max(posture_violation(take(sub, i), qd[i], s[i]) for i in range(B))
        k = min(B, len(f_ref))
        gap = max(abs(posture_cost(take(sub, i), qd[i], s[i]) - f_ref[i]) / abs(f_ref[i]) for i in range(k))
        it_diff = np.abs(r.iterations - x.iterations)
        row = dict(dtype=dt, B=B, status_agree=float(np.mean(r.status == x.status)),
                   iterations_agree=float(np.mean(it_diff == 0)), iterations_max_diff=int(it_diff.max()),
                   solved_cuda=float(np.mean(r.status == 0)), solved_xla=float(np.mean(x.status == 0)),
                   max_abs_dqd=float(np.max(np.abs(r.qd - x.qd)[both])),
                   max_rel_dobj=float(np.max(np.abs(r.objective - x.objective)[both]
                                             / np.maximum(np.abs(x.objective[both]), 1e-300))),
                   max_viol=viol, max_gap=gap, it_med=float(np.median(r.iterations)),
                   it_max=int(r.iterations.max()),
                   status_pairs=sorted({(int(u), int(v)) for u, v in zip(r.status, x.status) if u != v}))
        out["agreement"].append(row)
        print(json.dumps(row), flush=True)
        for B in a.sizes:
            args = {k: jnp.asarray(v[:B], dtype) for k, v in probs.items()}
            for w, r in itertools.product(a.warps, a.maxrreg):
                qp_cuda.WARPS, qp_cuda.MAXRREG = w, r or None
                jax.clear_caches()  # the settings are read when a call is traced
                sec = best_time(lambda: qp.solve_posture_qp(**args, backend="cuda"), a.reps)  # noqa: B023 (called at once)
                row = dict(dtype=dt, B=B, warps=w, maxrreg=r, qps=B / sec, seconds=sec)
                out["timing"].append(row)
                print(json.dumps(row), flush=True)
        qp_cuda.WARPS, qp_cuda.MAXRREG = defaults
        jax.clear_caches()
    with open(a.out, "w") as f:
        json.dump(out, f, indent=1)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
